#!/usr/bin/env bash
# The harder generator's benchmark on one GPU machine (16 CPU cores), tasks split over
# processes that share the GPU; each writes its own bench_execution JSON and log under $OUT.
# usage (repository root, on the GPU machine, the cp312 wheels of mujoco & co. in .whl/):
#   bash run.sh FIRST TASKS PROCS LIMIT_S
# The run whose logs lie beside this file wrote 28 files under $OUT, of which the device tool
# brought back 8 (logs only: it returns a limited number of files); this version packs them
# into one archive, results.tgz, every 30 s. The compilation cache lies in the repository's
# ignored .jax_cache/, which the device machine keeps between calls while it stays warm.
first=$1; total=$2; procs=$3; limit=$4
site=$(mktemp -d)  # the carried wheels are installed here
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$site" .whl/*.whl || exit 1
export PYTHONPATH=$site:$PWD JAX_DEFAULT_MATMUL_PRECISION=highest XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1 JAXPLAN_CACHE_DIR=$PWD/.jax_cache
nvidia-smi --query-gpu=name --format=csv,noheader
work=$(mktemp -d)
pack() { tar czf "$OUT/.results.tgz" -C "$work" . && mv "$OUT/.results.tgz" "$OUT/results.tgz"; }
(while sleep 30; do pack; done) &  # what is done comes back even if the call is cut off
packer=$!
per=$(( (total + procs - 1) / procs ))
for ((p = 0; p < procs; p++)); do
  lo=$(( first + p * per )); n=$per
  if (( lo + n > first + total )); then n=$(( first + total - lo )); fi
  (( n <= 0 )) && break
  timeout --signal=INT "$limit" python3 scripts/bench_execution.py --generator varied \
    --first-task $lo --tasks $n --seeds 16 --task-batch 5 --device gpu --check \
    --out "$work/varied_$lo.json" >"$work/log_$lo.txt" 2>&1 &
done
wait $(jobs -p | grep -v "^$packer$")
kill $packer; pack
grep -h "tasks (" "$work"/log_*.txt | tail -n 20
