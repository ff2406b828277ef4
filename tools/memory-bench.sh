#!/usr/bin/env bash
# Peak memory of `stenoscope keyframe --per-frame` on a 1-minute and a 20-minute
# 1080p H.264 recording (issue 15, item 5: the 20-minute peak must stay within
# 10 % of the 1-minute one). Not part of `cargo test`: the 20-minute file takes
# minutes to encode and to read on 2 cores.
#
#   tools/memory-bench.sh [WORKDIR]        # default: a temporary folder, removed afterwards
#
# Needs ffmpeg (libx264) and GNU time (/usr/bin/time). Builds the release
# binary, encodes both clips (testsrc2 at 1920x1080, 25 fps, ultrafast, a sync
# sample every 2 s), runs the pass with each decoder and prints peak RSS: GNU
# time's "Maximum resident set size" (the largest of stenoscope and the ffmpeg
# children it waited for) and stenoscope's own VmHWM, read from /proc while it
# runs. Set KEEP=1 to keep the clips.
set -euo pipefail
cd "$(dirname "$0")/.."
work="${1:-$(mktemp -d)}"
mkdir -p "$work"
cleanup() { [ "${KEEP:-0}" = 1 ] || rm -f "$work"/clip-*.mp4; }
trap cleanup EXIT

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/stenoscope-target}"
cargo build --release --bin stenoscope >&2
bin="$CARGO_TARGET_DIR/release/stenoscope"

make_clip() { # minutes -> path
  local out="$work/clip-$1min.mp4"
  if [ ! -s "$out" ]; then
    ffmpeg -hide_banner -loglevel error -y -f lavfi \
      -i "testsrc2=size=1920x1080:rate=25" -t "$(( $1 * 60 ))" \
      -c:v libx264 -preset ultrafast -pix_fmt yuv420p -g 50 "$out"
  fi
  echo "$out"
}

peak_kib() { # decoder clip -> "tree own": peak RSS in KiB of the process tree and of stenoscope alone
  /usr/bin/time -v "$bin" keyframe "$2" --per-frame --decoder "$1" --json "$work/out.json" \
    2> "$work/time.txt" >/dev/null &
  local tpid=$! spid="" own=0 hwm
  while [ -z "$spid" ] && kill -0 "$tpid" 2>/dev/null; do spid=$(pgrep -P "$tpid" || true); sleep 0.1; done
  # VmHWM is the process's own peak; read it until the process ends.
  while [ -n "$spid" ] && hwm=$(awk '/VmHWM/ {print $2}' "/proc/$spid/status" 2>/dev/null) && [ -n "$hwm" ]; do
    own=$hwm; sleep 0.5
  done
  wait "$tpid"
  echo "$(awk -F': ' '/Maximum resident set size/ {print $2}' "$work/time.txt") $own"
}

short=$(make_clip 1)
long=$(make_clip 20)
echo "peak RSS in MiB: 'tree' is GNU time's maximum (stenoscope or an ffmpeg child it ran), 'own' stenoscope's VmHWM"
printf '%-9s %12s %12s %8s %12s %12s %8s\n' decoder "tree 1-min" "tree 20-min" growth "own 1-min" "own 20-min" growth
for dec in ${DECODERS:-ffmpeg openh264}; do
  read -r ta oa < <(peak_kib "$dec" "$short")
  read -r tb ob < <(peak_kib "$dec" "$long")
  awk -v d="$dec" -v ta="$ta" -v tb="$tb" -v oa="$oa" -v ob="$ob" \
    'BEGIN { printf "%-9s %12.1f %12.1f %7.1f%% %12.1f %12.1f %7.1f%%\n", d, ta/1024, tb/1024, (tb-ta)*100/ta, oa/1024, ob/1024, (ob-oa)*100/oa }'
done
