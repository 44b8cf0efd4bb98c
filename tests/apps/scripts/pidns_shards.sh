#!/usr/bin/env bash
# pidns_shards.sh BIN_DIR DATA OUT [dlf-batch flags...]
# Two dlf-batch shards on one --out, as on two nodes: shard 0 in this PID namespace, shard 1 in
# a new one (unshare --pid --fork --mount-proc), where shard 0's pids do not exist. Shard 0 is
# frozen (SIGSTOP) at a moment when one of its temporaries is in flight; shard 1 then runs from
# start to end (its start-up clean-up is where another namespace's temporaries were deleted);
# shard 0 resumes and must finish. Prints "caught=1" when a temporary was in flight at the
# freeze, then both exit codes; exits with their sum.
set -u
bin=$1 data=$2 out=$3
shift 3
mkdir -p "$out"
"$bin/dlf-batch" --root "$data" --out "$out" "$@" --shard 0 --num_shards 2 > "$out.log0" 2>&1 &
shard0=$!
caught=0
for _ in $(seq 4000); do
  kill -STOP "$shard0" 2>/dev/null || break
  if [ -n "$(find "$out" \( -name '*.tmp.*' -o -name '*.dlf-tmp.*' \) -print -quit 2>/dev/null)" ]; then
    caught=1
    break
  fi
  kill -CONT "$shard0" 2>/dev/null
  sleep 0.002
done
unshare --pid --fork --mount-proc "$bin/dlf-batch" --root "$data" --out "$out" "$@" \
  --shard 1 --num_shards 2 > "$out.log1" 2>&1
b=$?
kill -CONT "$shard0" 2>/dev/null
wait "$shard0"
a=$?
echo "caught=$caught shard0=$a shard1=$b"
exit $((a + b))
