# The README's real-time pair alone, as .ci/run runs it inside the vcan VM once the host's own
# steps are done (and once more if it fails there and only there) (sh; cwd: the checkout; files go
# to $VM_OUT). The lines are taken from .ci/vm/two-process.sh's README block, from the rig's
# `--time-scale` line to its end (.ci/vm/lockstep-pairs.sh runs the lines before it).
# ICDDR_VM_PRINT_LINES=1: print the lines, run nothing.
set -eu
REPO=$(pwd)
cd "$VM_OUT"
sed -n '/^# BEGIN README/,/^# END README/p' "$REPO/.ci/vm/two-process.sh" \
    | sed -n '/--time-scale/,$p' | grep -v '^# END README' > rt-pair-lines.sh
test -s rt-pair-lines.sh
if [ "${ICDDR_VM_PRINT_LINES:-}" = 1 ]; then cat rt-pair-lines.sh; exit 0; fi
# a rig left in the background (the master failed) must not outlive the script
trap 'kill $! 2>/dev/null || true' EXIT
. ./rt-pair-lines.sh
