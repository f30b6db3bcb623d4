# Sourced by scripts/setup.sh --libtorch pip: the virtual environment .venv-torch/ with PyPI's
# PyTorch 2.x (pinned in scripts/requirements-torch.txt), and CMAKE_ARGS that build against the
# LibTorch inside it. Idempotent: pip runs only when the requirements file changed.
VENV=.venv-torch
stamp="$VENV/.test3r-requirements"
req_hash=$(sha256sum scripts/requirements-torch.txt | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$req_hash" ]; then
  [ -x "$VENV/bin/python" ] || /usr/bin/python3 -m venv --system-site-packages "$VENV"
  echo "setup: pip install -r scripts/requirements-torch.txt into $VENV (several GB the first time)"
  "$VENV/bin/pip" install -q --disable-pip-version-check -r scripts/requirements-torch.txt
  echo "$req_hash" > "$stamp"
fi
TORCH_DIR=$("$VENV/bin/python" -c 'import os, torch; print(os.path.dirname(torch.__file__))')
# The wheel's CMake config looks for a CUDA toolkit laid out as /usr/local/cuda is: bin/nvcc,
# include/, lib/ with unversioned library names. The nvidia-* wheels hold the same files under
# nvidia/cu13/; a folder of links gives them that layout.
CUDA_ROOT="$PWD/$VENV/cuda"
if [ ! -x "$CUDA_ROOT/bin/nvcc" ]; then
  cu=$("$VENV/bin/python" -c 'import nvidia, os; print(os.path.join(nvidia.__path__[0], "cu13"))')
  rm -rf "$CUDA_ROOT" && mkdir -p "$CUDA_ROOT/lib"
  for d in bin include nvvm; do ln -s "$cu/$d" "$CUDA_ROOT/$d"; done
  for f in "$cu"/lib/*; do
    ln -s "$f" "$CUDA_ROOT/lib/"
    case "$f" in *.so.*) b=$(basename "$f"); ln -sf "$f" "$CUDA_ROOT/lib/${b%%.so.*}.so" ;; esac
  done
  ln -s lib "$CUDA_ROOT/lib64"
fi
# The torch folder itself comes first in the prefix path, so that find_library takes the wheel's
# libtorch/libc10 and not Debian's libtorch-dev in /usr/lib (the wheel's config searches its own
# lib folder only after the system's).
CMAKE_ARGS=(-DCMAKE_PREFIX_PATH="$TORCH_DIR;$TORCH_DIR/share/cmake"
            -DCUDA_TOOLKIT_ROOT_DIR="$CUDA_ROOT" -DCMAKE_CUDA_COMPILER="$CUDA_ROOT/bin/nvcc"
            -DTEST3R_EXPECT_TORCH_DIR="$TORCH_DIR")
