#!/usr/bin/env bash
# Times `stenoscope keyframe` against the Python/OpenCV reference of step 1
# (tools/reference_step1.py) on the same 640x512 H.264 MP4 with the same fixed
# circular field of view, the two alternated, and prints the median wall time
# of each and the median ratio. Needs a release build and opencv-python:
#   pip install opencv-python-headless
# Usage: tools/reference-bench.sh [RUNS] [FRAMES]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-7}
frames=${2:-120}
bin=${CARGO_TARGET_DIR:-target}/release/stenoscope
[ -x "$bin" ] || cargo build --release
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bin" synth "$work/p" --frames "$frames" --size 640x512 >/dev/null
video="$work/p/video.mp4"
circle=320,256,300
ours=("$bin" keyframe "$video" --fov "circle:$circle")
ref=(python3 tools/reference_step1.py "$video" --circle "$circle")
k1=$("${ours[@]}" 2>/dev/null | sed -n 's/^  "keyframe": \([0-9null]*\),*/\1/p')
k2=$("${ref[@]}" | sed -n 's/.*"keyframe": \([0-9null]*\).*/\1/p')
echo "keyframe: stenoscope $k1, reference $k2"
now() { date +%s%N; }
a=(); b=(); r=()
for _ in $(seq "$runs"); do
  t0=$(now); "${ours[@]}" >/dev/null 2>&1; t1=$(now)
  "${ref[@]}" >/dev/null; t2=$(now)
  a+=($(( (t1 - t0) / 1000000 ))); b+=($(( (t2 - t1) / 1000000 )))
  r+=("$(awk -v a="$((t1 - t0))" -v b="$((t2 - t1))" 'BEGIN { printf "%.3f", b / a }')")
done
median() { printf '%s\n' "$@" | sort -n | awk '{v[NR]=$1} END {print v[int((NR+1)/2)]}'; }
echo "stenoscope keyframe: median $(median "${a[@]}") ms"
echo "reference (OpenCV):  median $(median "${b[@]}") ms"
echo "reference / stenoscope: median $(median "${r[@]}")x"
