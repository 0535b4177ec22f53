#!/usr/bin/env bash
# Images to a COLMAP model, eto against COLMAP's own SIFT pipeline on the same images, same
# machine, same mapper options, one after the other (run it alone on a quiet machine):
#   COLMAP: feature_extractor + sequential_matcher (or exhaustive_matcher) + mapper
#   eto:    eto match-pairs (COLMAP tables written) + mapper
# The mapper runs RUNS times on each database (it is not deterministic). Prints one row per
# mapper run and per side (matching seconds, mapper seconds, total, registered images,
# models, 3D points, mean reprojection error) and writes OUT/table.md.
#   scripts/bench-reconstruction.sh IMAGES_DIR [OUT]
# Environment (defaults in brackets):
#   PAIRS       "sequential K" or "exhaustive" ["sequential 5"]
#   RUNS        mapper runs per side [3]
#   THREADS     threads for every step, both sides [2]
#   ETO_FLAGS   more flags for `eto match-pairs` (e.g. "--max-keypoints 4000") [""]
#   TABLES      ';'-separated flag sets of `eto merge`, e.g. "--max-keypoints 4000;
#               --merge-radius 1": match once, then write COLMAP's tables once per set (its
#               time added to the matching time) and run the mapper RUNS times on each; one
#               side per set, named by its flags [""]
#   SEEDS       perturbed databases per side [0]: after the RUNS runs on a database, the mapper
#               runs once on each of SEEDS copies of it with a random DROP % of its verified
#               matches left out (seeds 1..SEEDS; rows "seed S"). Repeated runs on one
#               database agree within about a second, but such a perturbation can move eto's
#               mapper time by half and its registered images by half (docs/MATCH_PAIRS.md):
#               compare designs over seeds, not over runs
#   DROP        percent of each verified pair's matches a perturbed copy leaves out [3]
#   SINGLE_CAMERA  1: one camera for all images (video), 0: one per image [1]
#   ETO_BIN     the eto binary [build/eto]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[[ $# -ge 1 ]] || { echo "usage: $0 IMAGES_DIR [OUT]" >&2; exit 2; }
images=$(realpath "$1")
out=$(realpath -m "${2:-runs/bench-reconstruction}")
pairs=${PAIRS:-sequential 5} runs=${RUNS:-3} threads=${THREADS:-2}
eto_flags=${ETO_FLAGS:-} single=${SINGLE_CAMERA:-1} eto=${ETO_BIN:-build/eto}
tables=${TABLES:-} seeds=${SEEDS:-0} drop=${DROP:-3}
[[ $seeds =~ ^[0-9]+$ ]] || { echo "SEEDS must be a count, got '$seeds'" >&2; exit 2; }
[[ $drop =~ ^[0-9]+(\.[0-9]+)?$ ]] && awk -v d="$drop" 'BEGIN { exit !(d < 100) }' ||
  { echo "DROP must be a percent under 100, got '$drop'" >&2; exit 2; }
[[ -d $images ]] || { echo "$images is not a folder of images" >&2; exit 2; }
[[ -x $eto ]] || { echo "$eto not found: run scripts/build.sh first" >&2; exit 1; }
command -v colmap >/dev/null || { echo "colmap not found: apt-get install colmap" >&2; exit 1; }
read -r mode overlap <<<"$pairs"
case $mode in
  sequential) [[ $overlap =~ ^[0-9]+$ ]] || { echo "PAIRS: 'sequential K' needs K" >&2; exit 2; } ;;
  exhaustive) ;;
  *) echo "PAIRS must be 'sequential K' or 'exhaustive', got '$pairs'" >&2; exit 2 ;;
esac
export QT_QPA_PLATFORM=offscreen
rm -rf "$out/colmap" "$out"/eto*
mkdir -p "$out/colmap" "$out/eto"

now() { date +%s.%N; }
seconds() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
sum() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", a + b }'; }
log() { echo "  $*" >&2; }

# The largest model of a mapper's output: registered images, 3D points, mean reprojection
# error, and how many models the mapper made.
model_stats() {  # SPARSE_DIR
  local best="" best_n=-1 n models=0 stats
  for m in "$1"/*/; do
    [[ -f $m/images.bin || -f $m/images.txt ]] || continue
    models=$((models + 1))
    stats=$(colmap model_analyzer --path "$m" 2>&1 | awk -F': ' '
      /Registered images/ { r = $2 } /^Points:/ { p = $2 }
      /Mean reprojection error/ { e = $2; sub(/px/, "", e) }
      END { printf "%d %d %s", r, p, e }')
    n=${stats%% *}
    if [[ ${n:-0} -gt $best_n ]]; then best_n=$n best=$stats; fi
  done
  if [[ -z $best ]]; then echo "0 0 0 -"; return; fi
  echo "$best $models"
}

# A copy of a database with a random share of each verified pair's matches left out.
perturb() {  # DATABASE OUT PERCENT SEED
  python3 - "$@" <<'EOF'
import random, shutil, sqlite3, struct, sys
src, dst, percent, seed = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
shutil.copyfile(src, dst)
c = sqlite3.connect(dst)
rng = random.Random(seed)
for pair_id, rows, data in c.execute(
        "SELECT pair_id, rows, data FROM two_view_geometries WHERE rows > 0").fetchall():
    ids = struct.unpack(f"<{2 * rows}I", data)
    kept = [ids[2 * r:2 * r + 2] for r in range(rows) if rng.random() * 100 >= percent]
    c.execute("UPDATE two_view_geometries SET rows = ?, data = ? WHERE pair_id = ?",
              (len(kept), struct.pack(f"<{2 * len(kept)}I", *(i for k in kept for i in k)),
               pair_id))
c.commit()
EOF
}

rows=()
mapper_run() {  # SIDE DATABASE MATCH_SECONDS LABEL
  local side=$1 db=$2 match_s=$3 label=$4 t0 t1 map_s
  mkdir -p "$out/$side/sparse-$label"
  log "$side: mapper, $label"
  t0=$(now)
  # A mapper that finds no initial pair exits non-zero: a row with nothing registered.
  colmap mapper --database_path "$db" --image_path "$images" --output_path "$out/$side/sparse-$label" \
    --Mapper.num_threads "$threads" >"$out/$side/mapper-$label.log" 2>&1 || true
  t1=$(now)
  map_s=$(seconds "$t0" "$t1")
  read -r reg pts err models <<<"$(model_stats "$out/$side/sparse-$label")"
  rows+=("| $side | ${label/-/ } | $match_s | $map_s | $(sum "$match_s" "$map_s") | $reg | $models | $pts | $err |")
}
mapper_runs() {  # SIDE DATABASE MATCH_SECONDS
  local side=$1 db=$2 match_s=$3 r
  for ((r = 1; r <= runs; ++r)); do mapper_run "$side" "$db" "$match_s" "$r"; done
  for ((r = 1; r <= seeds; ++r)); do
    perturb "$db" "$out/$side/perturbed$r.db" "$drop" "$r"
    mapper_run "$side" "$out/$side/perturbed$r.db" "$match_s" "seed-$r"
  done
}

n_images=$(find "$images" -type f \( -iname '*.jpg' -o -iname '*.jpeg' -o -iname '*.png' \) | wc -l)

# COLMAP's own pipeline.
log "colmap: features and matches"
db=$out/colmap/database.db
t0=$(now)
colmap feature_extractor --database_path "$db" --image_path "$images" \
  --ImageReader.single_camera "$single" --SiftExtraction.use_gpu 0 \
  --SiftExtraction.num_threads "$threads" >"$out/colmap/features.log" 2>&1
if [[ $mode == sequential ]]; then
  colmap sequential_matcher --database_path "$db" --SiftMatching.use_gpu 0 \
    --SiftMatching.num_threads "$threads" --SequentialMatching.overlap "$overlap" \
    --SequentialMatching.quadratic_overlap 0 >"$out/colmap/matches.log" 2>&1
else
  colmap exhaustive_matcher --database_path "$db" --SiftMatching.use_gpu 0 \
    --SiftMatching.num_threads "$threads" >"$out/colmap/matches.log" 2>&1
fi
t1=$(now)
mapper_runs colmap "$db" "$(seconds "$t0" "$t1")"

# eto.
log "eto: match-pairs"
db=$out/eto/database.db
pair_flag=$([[ $mode == sequential ]] && echo "--sequential $overlap" || echo "--exhaustive")
camera_flag=$([[ $single == 1 ]] && echo "--single-camera" || true)
no_colmap=$([[ -n $tables ]] && echo "--no-colmap" || true)
t0=$(now)
# shellcheck disable=SC2086  # the flags are lists
"$eto" --threads "$threads" match-pairs --images "$images" $pair_flag --out "$db" $camera_flag \
  $eto_flags $no_colmap >"$out/eto/match-pairs.log" 2>&1 || { cat "$out/eto/match-pairs.log" >&2; exit 1; }
t1=$(now)
match_s=$(seconds "$t0" "$t1")
databases=()
if [[ -z $tables ]]; then
  mapper_runs eto "$db" "$match_s"
  databases=("eto:$db")
else
  IFS=';' read -ra table_sets <<<"$tables"
  for flags in "${table_sets[@]}"; do
    read -ra flag_words <<<"$flags"
    side=eto$(sed 's/ --/ /g; s/[^A-Za-z0-9.]\+/-/g; s/-$//' <<<" $flags")
    [[ $side != eto ]] || side=eto-defaults
    mkdir -p "$out/$side"
    log "eto: COLMAP tables with ${flags:-the defaults}"
    t0=$(now)
    # shellcheck disable=SC2086  # camera_flag is empty or one flag
    "$eto" --threads "$threads" merge --out "$out/$side/database.db" "$db" $camera_flag \
      "${flag_words[@]}" >"$out/$side/merge.log" 2>&1 || { cat "$out/$side/merge.log" >&2; exit 1; }
    t1=$(now)
    mapper_runs "$side" "$out/$side/database.db" "$(sum "$match_s" "$(seconds "$t0" "$t1")")"
    databases+=("$side:$out/$side/database.db")
  done
fi
keypoints() {  # DATABASE: mean keypoints per image, matches in all
  python3 - "$1" <<'EOF'
import sqlite3, sys
c = sqlite3.connect(sys.argv[1])
k = c.execute("SELECT AVG(rows) FROM keypoints").fetchone()[0] or 0
m = c.execute("SELECT SUM(rows) FROM matches").fetchone()[0] or 0
v = c.execute("SELECT COUNT(*) FROM two_view_geometries WHERE rows > 0").fetchone()[0]
print(f"{k:.0f} keypoints per image, {m} matches, {v} verified pairs")
EOF
}

{
  echo "images: $images ($n_images), pairs: $pairs, threads: $threads, eto flags: ${eto_flags:-none}"
  echo "colmap database: $(keypoints "$out/colmap/database.db")"
  for d in "${databases[@]}"; do echo "${d%%:*} database: $(keypoints "${d#*:}")"; done
  echo
  echo "| pipeline | mapper run | matching s | mapper s | total s | registered | models | points | reprojection px |"
  echo "|---|---|---|---|---|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
} | tee "$out/table.md"
