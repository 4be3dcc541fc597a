# The README's "Rig and master as separate processes on vcan0", as .ci/run runs it inside the vcan
# VM (sh; cwd: the checkout; files go to $VM_OUT).  Between the two BEGIN/END marks the lines are
# the README's, word for word (tests/test_readme_vcan.py checks it).
set -eu
cd "$VM_OUT"
# a rig left in the background (the master failed) must not outlive the script
trap 'kill $! 2>/dev/null || true' EXIT
# BEGIN README
python -B -m hil rig --interface socketcan --channel vcan0 --lockstep --log rig.log &
python -B -m hil run --interface socketcan --channel vcan0 --external-rig --lockstep --json lockstep.json
wait $!
python -B -m hil rig --interface socketcan --channel vcan0 --lockstep &
python -B -m hil conformance --interface socketcan --channel vcan0 --lockstep --json conformance.json > conformance.txt
wait $!
python -B -m hil rig --interface socketcan --channel vcan0 --time-scale 0.05 --feedback-window 4 --max-lag 100 --json rig-rt.json &
python -B -m hil run --interface socketcan --channel vcan0 --external-rig --time-scale 0.05 --feedback-window 4 --movements I --json run-rt.json
kill $! && wait $!
# END README
