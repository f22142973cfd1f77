# The warp-lang wheel (149 MB) onto the GPU machine, whose calls carry at most 64 MB: three parts
# in .whl_warp1..3 (make them with `split -b 50M -d warp_lang-*.whl warp.part`), each carried by
# its own call while the machine stays warm (ignored paths and /tmp persist between calls then):
#   call 1: carry [.whl_train, .whl_mjx]  command: source experiments/device_env.sh
#   call k = 2, 3, 4: carry [.whl_warpK-1]   command: STAGE=part bash experiments/device_warp.sh
#   call 5 (no carry): STAGE=install bash experiments/device_warp.sh && <the mjx-warp job>
# The install stage joins the parts, checks the wheel's sha256 and installs it into /tmp/site_warp.
WHEEL_SHA=c797f5f4aa9925f676e20dd28e5416fee794499f3f3c0a5b66f2d4dfc2de9e32
mkdir -p /tmp/warp_parts
case "${STAGE:-}" in
  part)
    cp .whl_warp*/warp.part* /tmp/warp_parts/ && ls -la /tmp/warp_parts ;;
  install)
    cat /tmp/warp_parts/warp.part* > /tmp/warp_lang-1.19.0-py3-none-manylinux_2_28_x86_64.whl
    echo "$WHEEL_SHA  /tmp/warp_lang-1.19.0-py3-none-manylinux_2_28_x86_64.whl" | sha256sum -c - \
      || exit 1
    python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site_warp \
      /tmp/warp_lang-1.19.0-py3-none-manylinux_2_28_x86_64.whl || exit 1
    echo "export PYTHONPATH=/tmp/site:/tmp/site_warp:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false" ;;
  *)
    echo "STAGE=part or STAGE=install" >&2; exit 2 ;;
esac
