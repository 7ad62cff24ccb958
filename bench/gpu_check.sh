#!/usr/bin/env bash
# The checks that need a GPU, as one command on a machine with CUDA: the suite's CUDA tests,
# env=operations training on device=cuda, and the seeds bench on the GPU (issues #27 and #29).
#
#   here, once:    make gpu-wheels          # .whl/ (ignored): what a bare CUDA image lacks, for Python 3.12
#   on the GPU:    bash bench/gpu_check.sh OUT_DIR
#
# Where PYTHON (default python3) lacks TorchRL or Hydra, the script installs .whl/ into /tmp/site
# (torch itself is the machine's own CUDA build); it imports the project from this checkout. It
# writes into OUT_DIR gpu_check.log (everything printed), summary.txt (each check's exit status and
# seconds), operations_metrics.json (the env=operations run's evaluation) and the bench's
# seeds_throughput_cuda.{json,md}, and exits 1 if a check failed, 2 without CUDA, 3 if the
# installation failed. Not yet run on a GPU; GPU_CHECK_BENCH=0 leaves the bench out.
#
# The CUDA cases of the resume and seeds tests ask for the same bits as on a CPU. On a GPU that
# needs deterministic kernels (additions by atomics, as in the backward of indexing, are not), so a
# failure there says that a CUDA run is not reproducible to the bit: worth knowing, and docs/training.md
# says so until it is measured.
set -uo pipefail
out=${1:?usage: bash bench/gpu_check.sh OUT_DIR}
mkdir -p "$out" && out=$(cd "$out" && pwd) || exit 2
cd "$(dirname "$0")/.." || exit 2
rm -f "$out/summary.txt"
exec > >(tee "$out/gpu_check.log") 2>&1
tee_pid=$!
finish() {  # the log complete before the caller collects OUT_DIR
    exec >&- 2>&-
    wait "$tee_pid"
}
trap finish EXIT
export PYTHONUNBUFFERED=1
python=${PYTHON:-python3}  # PYTHON=.venv/bin/python for a checkout with its own CUDA environment
if ! "$python" -c "import torchrl, hydra" 2>/dev/null && [ -d .whl ]; then  # a bare CUDA image
    "$python" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl/*.whl \
        || { echo "installing .whl/ failed"; exit 3; }
    export PYTHONPATH=/tmp/site:$PWD${PYTHONPATH:+:$PYTHONPATH}
else
    export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
fi
"$python" - <<'EOF' || exit 2
import torch, torchrl, tensordict
assert torch.cuda.is_available(), f"torch {torch.__version__} sees no CUDA device"
print(f"torch {torch.__version__} on {torch.cuda.get_device_name()}, torchrl {torchrl.__version__}, "
      f"tensordict {tensordict.__version__}")
major, minor = (int(part) for part in torch.__version__.split(".")[:2])
if (major, minor) < (2, 13):
    print(f"note: torch {torch.__version__} is older than the project's torch 2.13: these checks hold for it")
EOF
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader || true

status=0
check() {  # check NAME COMMAND...: runs it, records its exit status and seconds
    local name=$1 started=$SECONDS rc
    shift
    echo "=== $name: $*"
    "$@"
    rc=$?
    echo "$name: exit $rc, $((SECONDS - started)) s" | tee -a "$out/summary.txt"
    [ "$rc" -eq 0 ] || status=1
}

scratch=$(mktemp -d) || exit 2
# Every test with a CUDA case: the env (operations on, eager and compiled), a seed in a stack acting
# as its single run, the kill-and-resume of a run of seeds, the streams holding the GPU's generator.
check cuda_tests "$python" -m pytest -q -p no:cacheprovider -k cuda \
    tests/test_env_specs.py tests/test_seeds.py tests/test_resume.py tests/test_config_errors.py
check operations_training "$python" run.py env=operations device=cuda algo=commnet_ctde train=smoke \
    train.episodes=8 train.num_envs=4 logger=csv eval.episodes=4 eval.num_envs=4 eval.video=false \
    "hydra.run.dir=$scratch/operations"
cp "$scratch/operations/metrics.json" "$out/operations_metrics.json" 2>/dev/null || true
if [ "${GPU_CHECK_BENCH:-1}" != 0 ]; then
    check seeds_bench "$python" bench/seeds_throughput.py --device cuda --algos commnet_ctde,hybrid,dnn \
        --seeds 1,2,5,10 --repeats 1 --profile commnet_ctde --out "$out/seeds_throughput_cuda"
fi
rm -rf "$scratch"
exit $status
