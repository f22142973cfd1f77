#!/usr/bin/env bash
# Fetch, on a machine with network, the cp312 x86-64 wheels of what symjax needs beyond a GPU
# image's JAX / Flax / optax / orbax / numba / scipy / matplotlib / tqdm stack, into .whl/ (git
# ignores it): MuJoCo, MJX, tyro, Gymnasium (the CLI imports symjax.envs) and their pure-Python
# needs. About 19 MB.
set -euo pipefail
cd "$(dirname "$0")/.."
plat=(--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64
      --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64)
for p in mujoco==4.0.1 mujoco-core==4.0.1 mujoco-mjx==3.17.0 tyro==1.0.17 \
         docstring-parser==0.18.0 typeguard==4.7.0 trimesh==5.2.5 \
         gymnasium==1.4.0 farama-notifications==0.0.6 cloudpickle==3.1.3; do
  python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
    --implementation cp "${plat[@]}" -d .whl "$p"
done
ls -la .whl
