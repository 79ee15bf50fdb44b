#!/usr/bin/env bash
# Submits a gaitfind scan to Slurm as an array job of N shards and a merge job that runs
# when every shard has succeeded. See docs/cluster.md.
set -euo pipefail

usage() {
  cat >&2 <<'EOF'
Usage: submit.sh --model FILE --out DIR [options] [-- EXTRA SEARCH ARGS…]

Submits an array job of N tasks, task I running
  gaitfind search FILE --scan uniform [--search NAME] EXTRA… -o DIR/shard-I
(gaitfind picks shard I of N from SLURM_ARRAY_TASK_ID / _COUNT / _MIN), and a job
  gaitfind merge DIR/shard-0 … DIR/shard-(N-1) -o DIR/merged
that starts after all of them succeeded (afterok; it is cancelled if one fails).
Prints SEARCH_JOB=<id> and MERGE_JOB=<id> on stdout.

  -m, --model FILE        the model file (required)
  -o, --out DIR           where the shards, the merge and the logs go (required; must
                          not hold an earlier run; on a real cluster, a directory the
                          compute nodes see at the same path)
  -s, --search NAME       the [search.NAME] to scan (default: the model's first)
  -n, --shards N          how many array tasks (default 4)
  -g, --gaitfind PATH     the gaitfind binary (default: `gaitfind` on the nodes' PATH)
  -c, --cpus-per-task C   CPUs per job (sbatch --cpus-per-task, and --threads C for
                          search and merge); default: the cluster's, and gaitfind uses
                          the CPUs it is given
  -p, --partition P       sbatch --partition, for every job
  -t, --time LIMIT        sbatch --time, for every job (e.g. 30:00)
  -A, --account A         sbatch --account, for every job
      --max-running K     run at most K shards at once (--array=0-(N-1)%K)
      --sbatch-arg ARG    any other sbatch option for every job (repeatable),
                          e.g. --sbatch-arg=--mem=4G --sbatch-arg=--qos=short
      --merge-arg ARG     an argument for gaitfind merge (repeatable), e.g. --merge-arg=--svg
      --dry-run           write the job scripts, print the sbatch commands, submit nothing
  -h, --help              this message

Everything after `--` goes to `gaitfind search` (e.g. -- --grid 6 --tol 1e-10).
The job scripts are DIR/slurm/search.sh and DIR/slurm/merge.sh, the logs
DIR/logs/search-<job>_<task>.out and DIR/logs/merge-<job>.out.
EOF
  exit "${1:-2}"
}

die() {
  echo "submit.sh: $*" >&2
  exit 2
}

[ $# -gt 0 ] || usage
model="" out="" search="" shards=4 gaitfind=gaitfind cpus="" max_running="" dry_run=0
sbatch_args=() merge_args=() extra=()
# "${a[@]}" of an empty array is an error under `set -u` before bash 4.4 (still the bash
# of some clusters' login nodes), hence the ${a[@]+"${a[@]}"} below.

while [ $# -gt 0 ]; do
  case $1 in
    --*=*)
      # --opt=value: as --opt value.
      set -- "${1%%=*}" "${1#*=}" "${@:2}"
      continue
      ;;
    -h | --help) usage 0 ;;
    --dry-run)
      dry_run=1
      shift
      continue
      ;;
    --)
      shift
      extra=("$@")
      break
      ;;
  esac
  [ $# -ge 2 ] || set -- "$1" ""
  v=$2
  case $1 in
    -m | --model) model=$v ;;
    -o | --out) out=$v ;;
    -s | --search) search=$v ;;
    -n | --shards) shards=$v ;;
    -g | --gaitfind) gaitfind=$v ;;
    -c | --cpus-per-task) cpus=$v ;;
    -p | --partition) sbatch_args+=("--partition=$v") ;;
    -t | --time) sbatch_args+=("--time=$v") ;;
    -A | --account) sbatch_args+=("--account=$v") ;;
    --max-running) max_running=$v ;;
    --sbatch-arg) sbatch_args+=("$v") ;;
    --merge-arg) merge_args+=("$v") ;;
    *) die "unknown option '$1' (gaitfind search options go after --; see --help)" ;;
  esac
  [ -n "$v" ] || die "$1 needs a value (see --help)"
  shift 2
done

[ -n "$model" ] || die "--model is required (see --help)"
[ -n "$out" ] || die "--out is required (see --help)"
[ -f "$model" ] || die "--model $model: no such file"
positive() {
  [[ $2 =~ ^[1-9][0-9]*$ ]] || die "$1 $2: must be a positive whole number"
}
positive --shards "$shards"
[ -z "$cpus" ] || positive --cpus-per-task "$cpus"
[ -z "$max_running" ] || positive --max-running "$max_running"
for a in ${extra[@]+"${extra[@]}"}; do
  case $a in
    -o | --out | --out=* | --shard | --shard=*)
      die "'$a' after --: submit.sh sets the shard and the output directory itself" ;;
  esac
done

# Absolute paths: the jobs run elsewhere, in DIR.
model="$(cd "$(dirname "$model")" && pwd -P)/$(basename "$model")"
case $gaitfind in
  */*)
    [ -x "$gaitfind" ] || die "--gaitfind $gaitfind: not an executable file"
    gaitfind="$(cd "$(dirname "$gaitfind")" && pwd -P)/$(basename "$gaitfind")"
    ;;
esac
if [ -e "$out/merged" ] || [ -e "$out/shard-0" ] || [ -e "$out/slurm" ]; then
  die "--out $out already holds a run (shard-0, merged or slurm/): choose a new directory"
fi
mkdir -p "$out/logs" "$out/slurm"
out=$(cd "$out" && pwd -P)

# `bash` quoting of each word of "$@", on one line.
quoted() {
  local w line=""
  for w in "$@"; do
    line+="$(printf '%q' "$w") "
  done
  printf '%s' "${line% }"
}

# Shards split the uniform scan (a coarse-to-fine scan is not sharded).
search_cmd=("$gaitfind" search "$model" --scan uniform)
[ -z "$search" ] || search_cmd+=(--search "$search")
[ -z "$cpus" ] || search_cmd+=(--threads "$cpus")
search_cmd+=(${extra[@]+"${extra[@]}"})
cat >"$out/slurm/search.sh" <<EOF
#!/usr/bin/env bash
# Written by scripts/slurm/submit.sh: one shard of the scan; gaitfind picks shard
# SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT from the environment.
set -euo pipefail
: "\${SLURM_ARRAY_TASK_ID:?not an array task: submit this script with sbatch --array}"
exec $(quoted "${search_cmd[@]}") -o $(quoted "$out")/shard-"\$SLURM_ARRAY_TASK_ID"
EOF

merge_cmd=("$gaitfind" merge)
for ((i = 0; i < shards; i++)); do
  merge_cmd+=("$out/shard-$i")
done
merge_cmd+=(-o "$out/merged")
[ -z "$cpus" ] || merge_cmd+=(--threads "$cpus")
merge_cmd+=(${merge_args[@]+"${merge_args[@]}"})
cat >"$out/slurm/merge.sh" <<EOF
#!/usr/bin/env bash
# Written by scripts/slurm/submit.sh: merges the $shards shards into one result.
set -euo pipefail
exec $(quoted "${merge_cmd[@]}")
EOF
chmod +x "$out/slurm/search.sh" "$out/slurm/merge.sh"

array="0-$((shards - 1))"
[ -z "$max_running" ] || array+="%$max_running"
common=(--parsable --chdir="$out")
[ -z "$cpus" ] || common+=(--cpus-per-task="$cpus")
common+=(${sbatch_args[@]+"${sbatch_args[@]}"})
search_sbatch=(sbatch "${common[@]}" --job-name=gaitfind-search --array="$array"
  --output="$out/logs/search-%A_%a.out" "$out/slurm/search.sh")
# The merge job's sbatch command for search job $1. afterok: only when every task
# succeeded; kill-on-invalid-dep: a failed shard cancels the merge instead of leaving it
# pending for ever.
merge_sbatch() {
  merge_sbatch=(sbatch "${common[@]}" --job-name=gaitfind-merge --kill-on-invalid-dep=yes
    --dependency="afterok:$1" --output="$out/logs/merge-%j.out" "$out/slurm/merge.sh")
}

if [ "$dry_run" = 1 ]; then
  merge_sbatch '<search job id>'
  quoted "${search_sbatch[@]}"
  echo
  quoted "${merge_sbatch[@]}"
  echo
  exit 0
fi
command -v sbatch >/dev/null || die "sbatch not found: is this a Slurm login node?"
search_job=$("${search_sbatch[@]}")
search_job=${search_job%%;*}
[[ $search_job =~ ^[0-9]+$ ]] || die "sbatch printed '$search_job' instead of a job id"
merge_sbatch "$search_job"
if ! merge_job=$("${merge_sbatch[@]}"); then
  scancel "$search_job" || true
  die "the merge job was refused; cancelled the search job $search_job"
fi
merge_job=${merge_job%%;*}
echo "submit.sh: search array job $search_job ($shards shards), merge job $merge_job (after it succeeds); results in $out/merged" >&2
echo "SEARCH_JOB=$search_job"
echo "MERGE_JOB=$merge_job"
