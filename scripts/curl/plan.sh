#!/usr/bin/env bash
# Usage: plan.sh SCENARIO.json
# Submit a scenario to the planning service, follow its progress (Server-Sent Events) on stderr,
# and print the summary. The first line of stdout is "job ID STATUS". Exit 0 when the job
# succeeded. Environment: GCS_URL (default http://127.0.0.1:8000), GCS_API_KEY.
set -euo pipefail
. "$(dirname "$0")/common.sh"
if [ $# -ne 1 ] || [ ! -r "$1" ]; then
  echo "usage: $(basename "$0") SCENARIO.json" >&2
  exit 2
fi

request POST /plan -H 'Content-Type: application/json' --data-binary @"$1"
[ "$status" = 202 ] || fail
id=$(json 'd["id"]' < "$body_file")
echo "submitted job $id" >&2

# one progress line of a progress document `p`
generation='"generation %d/%d  PLR %.3f  kill %.3g  radar %.3g  altitude %.3g" % (p["generation"], p["generations"], p["metrics"]["path_length_ratio"] or 0, p["metrics"]["kill"] or 0, p["metrics"]["radar"] or 0, p["metrics"]["altitude"] or 0)'
event=""
while IFS= read -r line; do
  line=${line%$'\r'}
  case $line in
    "event: "*) event=${line#event: } ;;
    "data: "*)
      data=${line#data: }
      case $event in
        progress)
          printf '\r  %s  ' "$(json "(lambda p: $generation)(d)" <<<"$data")" >&2 ;;
        status)
          echo "  $(json 'd["status"]' <<<"$data")" >&2
          # the progress so far: all of it for a job that ended before the stream opened
          report=$(json "(lambda p: $generation if p else '')(d['progress'])" <<<"$data")
          [ -z "$report" ] || printf '\r  %s  ' "$report" >&2 ;;
        end)
          printf '\n  %s\n' "$(json 'd["status"]' <<<"$data")" >&2 ;;
      esac ;;
  esac
done < <(curl -sS -N "${auth[@]}" -H 'Accept: text/event-stream' "$GCS_URL/plan/$id/events")

request GET "/plan/$id"
[ "$status" = 200 ] || fail
json '"\n".join(["job %s %s" % (d["id"], d["status"])] + ([
    "scenario  %s (%s, seed %s)" % (d["result"]["scenario"], d["result"]["algorithm"], d["result"]["seed"]),
    "success   %s   feasible %s%s" % (d["result"]["success"], d["result"]["feasible"], "   (stopped early)" if d["result"].get("stopped_early") else ""),
    "metrics   " + "  ".join("%s=%.4g" % (k, v) for k, v in d["result"]["metrics"].items() if v is not None),
    "path      %d points, planned in %.2f s" % (len(d["result"]["path"]), d["result"]["elapsed_s"]),
] if d["result"] else []) + (["error     " + d["error"]] if d["error"] else []))' < "$body_file"
[ "$(json 'd["status"]' < "$body_file")" = succeeded ]
