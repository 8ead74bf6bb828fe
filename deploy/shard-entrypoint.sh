#!/bin/sh
# Runs one shard of a campaign; the shard index K comes from the engine
# (JOB_COMPLETION_INDEX, SLURM_ARRAY_TASK_ID or DCT_SHARD_INDEX, see docs/campaigns.md).
#   CAMPAIGN  the campaign file            OUT     where shard-K/ goes
#   SHARDS    how many shards in all       DCT_BENCH  the binary (default dct-bench)
#   JOBS      cases at once (default: every core the container may use)
# --resume: a restarted pod or a requeued task computes only the cases still missing.
set -eu
: "${CAMPAIGN:?set CAMPAIGN to the campaign file}"
: "${SHARDS:?set SHARDS to the number of shards}"
OUT="${OUT:-runs}"
BIN="${DCT_BENCH:-dct-bench}"
K="${JOB_COMPLETION_INDEX:-${SLURM_ARRAY_TASK_ID:-${DCT_SHARD_INDEX:-}}}"
if [ -z "$K" ]; then
    echo "shard-entrypoint: none of JOB_COMPLETION_INDEX, SLURM_ARRAY_TASK_ID, DCT_SHARD_INDEX is set" >&2
    exit 2
fi
if [ -n "${SLURM_ARRAY_TASK_MIN:-}" ] && [ -z "${JOB_COMPLETION_INDEX:-}" ]; then
    K=$((K - SLURM_ARRAY_TASK_MIN))
fi
set -- sweep "$CAMPAIGN" --shard "auto/$SHARDS" --out "$OUT/shard-$K" --resume --quiet
if [ -n "${JOBS:-}" ]; then
    set -- "$@" --jobs "$JOBS"
fi
# Exit 1 (a case failed a criterion) is a result, not a broken shard: the pod succeeds and the
# merge reports it. Exit 2 (unusable campaign or directory) fails the pod.
rc=0
"$BIN" "$@" || rc=$?
if [ "$rc" -eq 1 ]; then
    echo "shard-entrypoint: shard $K done; some cases failed (see $OUT/shard-$K/report.md)"
    exit 0
fi
exit "$rc"
