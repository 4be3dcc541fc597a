# The README's real-time pair alone, as .ci/run runs it once more inside the vcan VM when the
# first VM run failed there and only there (sh; cwd: the checkout; files go to $VM_OUT). The lines
# are taken from .ci/vm/two-process.sh's README block, from the rig's `--time-scale` line to its end.
set -eu
REPO=$(pwd)
cd "$VM_OUT"
trap 'kill $! 2>/dev/null || true' EXIT
sed -n '/^# BEGIN README/,/^# END README/p' "$REPO/.ci/vm/two-process.sh" \
    | sed -n '/--time-scale/,$p' | grep -v '^# END README' > rt-pair-lines.sh
test -s rt-pair-lines.sh
. ./rt-pair-lines.sh
