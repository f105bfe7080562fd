#!/usr/bin/env bash
# The torch backend's GPU checks and benchmark, as one script for a machine with CUDA.
#
# Prepare here (a machine with pip and PyPI), once per checkout:
#     echo /.whl/ >> .git/info/exclude
#     python3 -m pip download --no-deps --only-binary=:all: --python-version 3.12 -d .whl \
#         -r benchmarks/gpu/wheels.txt
# Run there (a Python with torch, numpy, pytest and pip; CUDA) from the repository root, carrying .whl
# (1.3 MiB), with OUT set to a folder for the results (versions.txt, tests.txt, bench.txt,
# bench-gpu.json, nvidia-smi.txt); it has not run on a GPU yet, so give it a generous timeout:
#     bash benchmarks/gpu/check.sh
#
# 1. The torch-backend tests with ODG_TEST_TORCH_DEVICE=cuda: the parity suite in float64 against the
#    per-agent reference (1e-9, identical events), float32 against numpy float64 (tolerances and the
#    event-mismatch bound of tests/test_backends.py), tensors on the device in and out, world k's
#    episodes on either backend, bad input; the vector env and fa_maddpg on CUDA (their CUDA tests).
# 2. bench_env.py's core section (numpy, this machine's CPU) and its torch section on the GPU at
#    B = 4096, 65536 and 1,048,576, float64 and float32.
set -uo pipefail
cd "$(dirname "$0")/../.." || exit 1
out="${OUT:-/tmp/odg-gpu-check}"
device="${ODG_CHECK_DEVICE:-cuda}"  # (cpu: a dry run of this script on a machine without a GPU)
mkdir -p "$out"
site=/tmp/odg-site
if [ -d .whl ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$site" .whl/*.whl \
    || { echo "installing .whl/ failed" >&2; exit 1; }
  export PYTHONPATH="$site:$PWD${PYTHONPATH:+:$PYTHONPATH}"
else
  export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
fi
export PYTHONUNBUFFERED=1 SDL_VIDEODRIVER=dummy MPLBACKEND=Agg
nvidia-smi > "$out/nvidia-smi.txt" 2>&1
python3 -c "import torch, numpy, odg_env; print('torch', torch.__version__, 'cuda', torch.cuda.is_available(), torch.cuda.get_device_name(0) if torch.cuda.is_available() else '-', 'numpy', numpy.__version__)" \
  | tee "$out/versions.txt" || exit 1

status=0
# (-m torch replaces the default selection: slow torch tests run too)
ODG_TEST_TORCH_DEVICE="$device" python3 -m pytest -q -p no:cacheprovider -m torch \
  tests/test_parity.py tests/test_backends.py 2>&1 | tee "$out/tests.txt" || status=1
python3 -m pytest -q -p no:cacheprovider tests/test_fa_maddpg_device.py "tests/test_vector_env.py::test_cuda_backend_returns_tensors_on_the_gpu" \
  2>&1 | tee -a "$out/tests.txt" || status=1
python3 benchmarks/bench_env.py --only core torch --torch-device "$device" --torch-sizes 4096 65536 1048576 \
  --repeats 5 --min-time 0.5 --out "$out/bench-gpu.json" 2>&1 | tee "$out/bench.txt" || status=1
exit "$status"
