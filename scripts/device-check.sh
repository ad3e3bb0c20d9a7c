#!/usr/bin/env bash
# GPU device check (issue #9 item 5): build with a GPU feature, run the model tests on the GPU,
# run `redmotion bench --device`, and write every log plus a summary to $OUT.
#
#   scripts/device-check.sh prepare   build here (needs cargo) into .devcheck/ for carrying
#   scripts/device-check.sh run       run what .devcheck/ holds (the GPU machine; no cargo needed)
#   scripts/device-check.sh           both, on a GPU machine that has cargo
#
# Settings (environment):
#   FEATURE  cuda | vulkan                    (default cuda)
#   DEVICE   the device to test, e.g. cuda:0  (default cuda:0 or vulkan:0 after FEATURE)
#   PARITY   b | a | none: which model's parity fixtures to bundle and run (default b)
#   BENCH    1 | 0: bundle and run `redmotion bench --paper` and `bench --train` (default 0)
#   SHARED   the shared folder with fixtures/ (default ../shared)
#   OUT      where results go (default ./devcheck-out)
#
# Why two stages: the GPU machines of this workplace have no Rust toolchain and no network, so
# the binaries are built on a CPU machine and carried (.devcheck/), at most 64 MiB per device
# call, and `../shared` does not travel. Sizes (measured 2026-12-14, FEATURE=vulkan): a test
# binary with a GPU backend is ~97 MiB stripped, ~17 MiB with xz; the fixtures are 35 MiB for B
# and 50 MiB for A (model-a.safetensors alone 47 MiB). So the bundle holds ONE test binary,
# tests/on_device.rs (every device-dependent model test; cargo feature `device-check`), xz-packed,
# and one model's fixtures; the benchmarks go in a call of their own:
#   call 1: PARITY=b BENCH=0    (~52 MiB: on_device + B fixtures)
#   call 2: PARITY=none BENCH=1 (on_device for the precision test + redmotion, both xz)
#   PARITY=a is ~67 MiB: over the limit, as long as the A weights are 47 MiB.
# `prepare` prints the bundle's size and warns above 64 MiB. With FEATURE=cuda the build
# itself needs the LLVM bundle of tracel-llvm-bundler in ~/.local/share/tracel/ (downloaded at
# build time; see crates/model/Cargo.toml). FEATURE=vulkan builds offline and needs the Vulkan
# loader on the GPU machine, which `prepare` downloads as Debian packages.
#
# Parity tolerances: the fixture README's, times REDMOTION_PARITY_TOL_SCALE (default 1; say which
# factor a GPU needed when you report it).
#
# The run stage keeps to 5 minutes: every step has its own timeout, and their sum is at most
# 300 s (LIMIT_SCALE=k multiplies them, for slow devices such as a software Vulkan:
#   FEATURE=vulkan DEVICE=vulkan:cpu LIMIT_SCALE=20 scripts/device-check.sh
# would check the GPU code paths without a GPU; with Mesa's lavapipe 22.3.6 / 25.0.7 the first
# cubecl kernel segfaults in the driver, so that does not work yet).
set -uo pipefail
cd "$(dirname "$0")/.."

# A DEVICE given to `run` wins over the one `prepare` recorded (the bundle fixes FEATURE and PARITY).
DEVICE_GIVEN=${DEVICE:-}
FEATURE=${FEATURE:-cuda}
case "$FEATURE" in
  cuda) DEVICE=${DEVICE:-cuda:0} ;;
  vulkan) DEVICE=${DEVICE:-vulkan:0} ;;
  *) echo "FEATURE must be cuda or vulkan, not '$FEATURE'" >&2; exit 2 ;;
esac
PARITY=${PARITY:-b}
case "$PARITY" in a|b|none) ;; *) echo "PARITY must be a, b or none, not '$PARITY'" >&2; exit 2 ;; esac
BENCH=${BENCH:-0}
case "$BENCH" in 0|1) ;; *) echo "BENCH must be 0 or 1, not '$BENCH'" >&2; exit 2 ;; esac
SHARED=${SHARED:-../shared}
OUT=${OUT:-$PWD/devcheck-out}
BUNDLE=.devcheck

prepare() {
  command -v cargo >/dev/null || { echo "prepare needs cargo" >&2; return 1; }
  if [ "$FEATURE" = cuda ] && [ ! -e "$HOME/.local/share/tracel/tracel-llvm-23.1.0-4/.tracel-llvm-installed" ]; then
    echo "warning: no LLVM bundle in ~/.local/share/tracel/tracel-llvm-23.1.0-4: the cuda build" \
         "downloads it from the internet and fails offline (use FEATURE=vulkan there)" >&2
  fi
  rm -rf "$BUNDLE" && mkdir -p "$BUNDLE/bin"
  grep -qx '/.devcheck/' .git/info/exclude 2>/dev/null || echo '/.devcheck/' >> .git/info/exclude
  local target=${CARGO_TARGET_DIR:-target}
  # One test binary with every device-dependent model test (tests/on_device.rs).
  cargo test --release -p model --features "$FEATURE device-check" --no-run --message-format=json \
      --test on_device > "$BUNDLE/build.json" || return 1
  python3 - "$BUNDLE" <<'EOF' || return 1
import json, shutil, sys
bundle = sys.argv[1]
for line in open(f"{bundle}/build.json"):
    msg = json.loads(line)
    exe = msg.get("executable")
    if msg.get("reason") == "compiler-artifact" and exe and msg["profile"]["test"]:
        shutil.copy(exe, f"{bundle}/bin/{msg['target']['name']}")
EOF
  if [ "$BENCH" = 1 ]; then
    cargo build --release -p redmotion --features "model/$FEATURE" || return 1
    cp "$target/release/redmotion" "$BUNDLE/bin/"
  fi
  strip "$BUNDLE"/bin/* || return 1
  xz -T0 -6 "$BUNDLE"/bin/* || return 1
  # Fixtures, under the layout testdata expects (REDMOTION_SHARED points here at run time).
  mkdir -p "$BUNDLE/shared/fixtures/model"
  local f files=()
  [ "$PARITY" = a ] && files+=(model-a.safetensors a-inputs.safetensors a-outputs-fixed.safetensors
                               a-outputs-legacy.safetensors a-grads.safetensors a-barlow.safetensors)
  [ "$PARITY" = b ] && files+=(model-b.safetensors b-inputs.safetensors b-outputs.safetensors)
  for f in ${files[@]+"${files[@]}"}; do
    cp "$SHARED/fixtures/model/$f" "$BUNDLE/shared/fixtures/model/" || return 1
  done
  if [ "$FEATURE" = vulkan ]; then
    # The Vulkan loader for the GPU machine (the NVIDIA driver there brings the ICD).
    mkdir -p "$BUNDLE/gl" /tmp/devcheck-apt/partial
    local o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/devcheck-apt'
    # shellcheck disable=SC2086
    apt-get $o update -qq && (cd "$BUNDLE/gl" && apt-get $o download libvulkan1) || return 1
  fi
  rm -f "$BUNDLE/build.json"
  printf 'FEATURE=%s\nDEVICE=%s\nPARITY=%s\nBENCH=%s\n' "$FEATURE" "$DEVICE" "$PARITY" "$BENCH" > "$BUNDLE/settings"
  du -sh "$BUNDLE"/* "$BUNDLE"
  local mib=$(( $(du -sk "$BUNDLE" | cut -f1) / 1024 ))
  [ "$mib" -le 64 ] || echo "warning: $BUNDLE is $mib MiB, over the 64 MiB carry limit (see the header)" >&2
}

# step NAME SECONDS CMD...: run with a timeout, log to $OUT/NAME.log, record rc and time.
step() {
  local name=$1 limit=$(( $2 * ${LIMIT_SCALE:-1} )); shift 2
  local t0=$SECONDS rc
  echo "== $name (limit ${limit}s): $*" | tee -a "$OUT/summary.txt"
  timeout "$limit" "$@" > "$OUT/$name.log" 2>&1
  rc=$?
  echo "   rc=$rc wall=$(( SECONDS - t0 ))s" | tee -a "$OUT/summary.txt"
  tail -n 3 "$OUT/$name.log" | sed 's/^/   | /' | tee -a "$OUT/summary.txt"
  return $rc
}

run() {
  [ -d "$BUNDLE/bin" ] || { echo "no $BUNDLE/bin: run 'prepare' first" >&2; return 1; }
  if [ -f "$BUNDLE/settings" ]; then
    # shellcheck disable=SC1091
    . "$BUNDLE/settings"
  fi
  [ -n "$DEVICE_GIVEN" ] && DEVICE=$DEVICE_GIVEN
  mkdir -p "$OUT" && : > "$OUT/summary.txt"
  echo "device check: FEATURE=$FEATURE DEVICE=$DEVICE PARITY=$PARITY BENCH=$BENCH $(date -u +%FT%TZ)" | tee -a "$OUT/summary.txt"
  if compgen -G "$BUNDLE/gl/*.deb" > /dev/null; then
    for f in "$BUNDLE"/gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
  fi
  local icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
  [ -z "${VK_DRIVER_FILES:-}" ] && [ -f "$icd" ] && export VK_DRIVER_FILES=$icd
  # Unpack the binaries (xz, or Python's lzma where the machine has no xz).
  local z
  for z in "$BUNDLE"/bin/*.xz; do
    [ -e "$z" ] || continue
    if command -v xz > /dev/null; then xz -dkf "$z"; else
      python3 -c 'import lzma, shutil, sys; shutil.copyfileobj(lzma.open(sys.argv[1]), open(sys.argv[1][:-3], "wb"))' "$z"
    fi || return 1
    chmod +x "${z%.xz}"
  done
  step gpu 10 nvidia-smi
  export REDMOTION_DEVICE=$DEVICE REDMOTION_SHARED=$PWD/$BUNDLE/shared RUST_BACKTRACE=1
  # CI=true: a missing fixture fails instead of skipping.
  export CI=true
  local fails=0
  local t="$BUNDLE/bin/on_device"
  step mixed_precision 30 "$t" --nocapture mixed_precision:: || fails=$((fails + 1))
  if [ "$PARITY" = a ]; then
    step parity_a 40 "$t" --nocapture --test-threads=1 parity_a:: || fails=$((fails + 1))
    # Gradients of the NLL and the Barlow Twins loss against the reference's.
    step parity_a_train 30 "$t" --nocapture --test-threads=1 parity_a_train:: || fails=$((fails + 1))
  fi
  if [ "$PARITY" = b ]; then
    # The .ckpt copy of the B weights stays home (24 MiB): skip the one test that reads it.
    step parity_b 40 "$t" --nocapture --test-threads=1 parity_b:: \
        --skip model_b_ckpt_and_safetensors_hold_the_same_weights || fails=$((fails + 1))
  fi
  if [ "$BENCH" = 1 ]; then
    # The paper's latency table: mean ± std of 7 runs x 10 loops, 1/8/64 agents, both variants.
    step bench 100 "$BUNDLE/bin/redmotion" bench --paper --device "$DEVICE" || fails=$((fails + 1))
    # Training samples/s of both paper presets at their batch sizes (A 32 agents, B 28 scenes;
    # TRAIN_BATCH overrides, e.g. for a small device).
    step train_bench 90 "$BUNDLE/bin/redmotion" bench --train --train-steps 5 \
        ${TRAIN_BATCH:+--train-batch "$TRAIN_BATCH"} --device "$DEVICE" || fails=$((fails + 1))
    cp "$OUT/bench.log" "$OUT/bench.txt" 2>/dev/null
    cp "$OUT/train_bench.log" "$OUT/train_bench.txt" 2>/dev/null
  fi
  echo "device check done: $fails step(s) failed" | tee -a "$OUT/summary.txt"
  [ "$fails" -eq 0 ]
}

case "${1:-all}" in
  prepare) prepare ;;
  run) run ;;
  all) prepare && run ;;
  *) echo "usage: $0 [prepare|run|all]" >&2; exit 2 ;;
esac
