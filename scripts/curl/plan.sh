#!/usr/bin/env bash
# Usage: plan.sh SCENARIO.json
# Submit a scenario to the planning service, follow its progress (Server-Sent Events) on stderr,
# and print the summary: whether the path is flyable (SPEC §3) and, if not, why (which zone,
# which clearance, where). The first line of stdout is "job ID STATUS".
# Exit status: 0 the job succeeded and its path is flyable; 1 the service answered with an
# error; 2 bad usage, or the service cannot be reached; 3 the job succeeded but its path is not
# flyable; 4 the job did not succeed (failed, interrupted or cancelled).
# Environment: GCS_URL (default http://127.0.0.1:8000), GCS_API_KEY.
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
# the verdict of a result `r` in one line, as gcs_planner.result.headline words it
headline='("flyable" if r.get("flyable") else "not assessed" if r.get("flyable") is None else (r.get("unflyable_reasons") or ["not flyable, no reason given"])[0])'
json '"\n".join(["job %s %s" % (d["id"], d["status"])] + ((lambda r, v, m: [
    "scenario  %s (%s, seed %s)" % (r["scenario"], r["algorithm"], r["seed"]),
    "success   %s   feasible %s%s" % (r["success"], r["feasible"], "   (stopped early)" if r.get("stopped_early") else ""),
    "metrics   " + "  ".join("%s=%.4g" % (k, x) for k, x in r["metrics"].items() if x is not None),
    "path      %d points, planned in %.2f s" % (len(r["path"]), r["elapsed_s"]),
] + ([
    "zones     " + ("no kill zones" if v.get("kill_zone_clearance") is None else "%s from kill zone %s (%s), required %s" % (
        m.get("kill_zone_clearance") is not None and "%.2f m" % m["kill_zone_clearance"] or "%.4g" % v["kill_zone_clearance"],
        v.get("nearest_missile"), v.get("nearest_missile_shape"),
        m.get("required_zone_clearance") is not None and "%.2f m" % m["required_zone_clearance"] or "%.4g" % v.get("required_zone_clearance", 0))),
    "terrain   %s above the ground, margin %s" % (
        m.get("terrain_clearance") is not None and "%.2f m" % m["terrain_clearance"] or "%.4g" % v.get("terrain_clearance", 0),
        m.get("terrain_margin") is not None and "%.2f m" % m["terrain_margin"] or "%.4g" % v.get("terrain_margin", 0)),
] if v else []) + (["flyable   yes"] if r.get("flyable") else ["flyable   not assessed"] if r.get("flyable") is None else
    ["flyable   NO: " + '"$headline"'] + ["          " + x for x in (r.get("unflyable_reasons") or [])[1:]])
)(d["result"], d["result"].get("verification") or {}, (d["result"].get("verification") or {}).get("metres") or {}) if d["result"] else []) + (["error     " + d["error"]] if d["error"] else []))' < "$body_file"
case "$(json 'd["status"]' < "$body_file")" in
  succeeded)
    [ "$(json 'bool(d["result"] and d["result"].get("flyable"))' < "$body_file")" = true ] || {
      echo "$(basename "$0"): not flyable: $(json "(lambda r: $headline)(d['result'])" < "$body_file")" >&2
      exit 3
    } ;;
  *) exit 4 ;;
esac
