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
# sample every 2 s), runs the pass with each decoder and prints peak RSS
# (GNU time's "Maximum resident set size", the largest of the process and the
# children it waited for, i.e. ffmpeg too). Set KEEP=1 to keep the clips.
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

peak_kib() { # decoder clip -> peak RSS in KiB
  /usr/bin/time -v "$bin" keyframe "$2" --per-frame --decoder "$1" --json "$work/out.json" \
    2> "$work/time.txt" >/dev/null
  awk -F': ' '/Maximum resident set size/ {print $2}' "$work/time.txt"
}

short=$(make_clip 1)
long=$(make_clip 20)
printf '%-9s %14s %14s %8s\n' decoder "1-min (MiB)" "20-min (MiB)" growth
for dec in ${DECODERS:-ffmpeg openh264}; do
  a=$(peak_kib "$dec" "$short")
  b=$(peak_kib "$dec" "$long")
  awk -v d="$dec" -v a="$a" -v b="$b" \
    'BEGIN { printf "%-9s %14.1f %14.1f %7.1f%%\n", d, a/1024, b/1024, (b-a)*100/a }'
done
