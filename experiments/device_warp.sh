# The warp-lang wheel (149 MB) onto the GPU machine, whose calls carry at most 64 MiB: three parts
# in .whl_warp1..3 (27,000,000 bytes, then the rest in two halves:
#   head -c 27000000 W > .whl_warp1/warp.part00; tail -c +27000001 W | head -c 61138737 \
#   > .whl_warp2/warp.part01; tail -c +88138738 W > .whl_warp3/warp.part02), each carried by its
# own call while the machine stays warm (ignored paths and /tmp persist between calls then; the
# idle release is 30 s, so the calls go back to back):
#   call 1: carry [.whl_train, .whl_mjx, .whl_warp1]
#           command: source experiments/device_env.sh && STAGE=part bash experiments/device_warp.sh
#   call 2: carry [.whl_warp2]  command: STAGE=part bash experiments/device_warp.sh
#   call 3: carry [.whl_warp3]  command: STAGE="part install" bash experiments/device_warp.sh && ...
# The install stage joins the parts, checks the wheel's sha256 and installs it into /tmp/site_warp;
# the jobs then run under PYTHONPATH=/tmp/site:/tmp/site_warp:$PWD (experiments/device_bench.sh).
WHEEL_SHA=c797f5f4aa9925f676e20dd28e5416fee794499f3f3c0a5b66f2d4dfc2de9e32
WHEEL=/tmp/warp_lang-1.19.0-py3-none-manylinux_2_28_x86_64.whl
mkdir -p /tmp/warp_parts
[ -n "${STAGE:-}" ] || { echo "STAGE=part and/or install" >&2; exit 2; }
for stage in $STAGE; do
  case "$stage" in
    part)
      cp .whl_warp*/warp.part* /tmp/warp_parts/ && ls -la /tmp/warp_parts || exit 1 ;;
    install)
      cat /tmp/warp_parts/warp.part* > $WHEEL
      echo "$WHEEL_SHA  $WHEEL" | sha256sum -c - || exit 1
      python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site_warp $WHEEL \
        || exit 1 ;;
    *)
      echo "unknown STAGE $stage: part or install" >&2; exit 2 ;;
  esac
done
