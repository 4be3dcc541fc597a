# The README's lockstep pairs: its two-process block (.ci/vm/two-process.sh) up to the real-time
# pair, as .ci/run runs them inside the vcan VM beside the host's tests (sh; cwd: the checkout;
# files go to $VM_OUT). The real-time pair, the rest of the block (.ci/vm/rt-pair.sh), runs in a
# VM of its own once the host is quiet: beside the host's work the guest stalls for a second and
# more now and then, which real time (rightly) does not survive. ICDDR_VM_PRINT_LINES=1: print
# the lines, run nothing.
set -eu
REPO=$(pwd)
cd "$VM_OUT"
sed -n '/^# BEGIN README/,/^# END README/p' "$REPO/.ci/vm/two-process.sh" \
    | sed '/--time-scale/,$d' | grep -v '^# BEGIN README' > lockstep-lines.sh
test -s lockstep-lines.sh
if [ "${ICDDR_VM_PRINT_LINES:-}" = 1 ]; then cat lockstep-lines.sh; exit 0; fi
# a rig left in the background (the master failed) must not outlive the script
trap 'kill $! 2>/dev/null || true' EXIT
. ./lockstep-lines.sh
