#!/bin/bash
# Time from Enter to every camera title showing a frame in `untether review` (tmux, polled every 10 ms).
# Usage: tests/benches/first_open.sh warm|run  (needs the triage dataset: cargo bench --profile dev --bench review_open -- --triage --gen-only)
BIN=${UNTETHER_BIN:-${CARGO_TARGET_DIR:-target}/debug/untether}
mode=$1
tmux kill-session -t fo 2>/dev/null
tmux new -d -s fo -x 120 -y 40 "UNTETHER_VIDEO_DECODER=$mode $BIN review /tmp/untether-bench/triage_500"
sleep 2.5
tmux send-keys -t fo C
sleep 0.3
for ep in 1 2 3; do
  tmux send-keys -t fo j; sleep 0.3
  t0=$(date +%s.%N)
  tmux send-keys -t fo Enter
  deadline=$(( $(date +%s) + 10 ))
  while [ "$(date +%s)" -lt "$deadline" ]; do
    s=$(tmux capture-pane -t fo -p)
    if echo "$s" | grep -q "cam_high · frame" && ! echo "$s" | grep -q "decoding"; then break; fi
    sleep 0.01
  done
  t1=$(date +%s.%N)
  echo "$mode open ep: $(echo "($t1-$t0)*1000" | bc) ms"
  tmux send-keys -t fo Escape; sleep 0.5
done
tmux kill-session -t fo
