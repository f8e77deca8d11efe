#!/usr/bin/env bash
# Usage: upload.sh ID ENDPOINT [--no-verify] [--force]
# Upload a finished job's mission over MAVLink (e.g. ENDPOINT udpout:127.0.0.1:14550), read it
# back and compare unless --no-verify, follow the upload (an operation) to its end and print the
# recorded outcome (its error says what the vehicle holds after a failure). Exit 0 when the vehicle
# accepted (and the read-back matched), 1 when the upload failed or the service answered with an
# error. A result that is not flyable (or has no geo origin) is refused (HTTP 409 naming what
# fails, exit 3) unless --force. Environment: GCS_URL, GCS_API_KEY, GCS_UPLOAD_WAIT_S (how long to
# follow the upload, default 600 s; the uploader itself gives up on a stall or its deadline).
set -euo pipefail
. "$(dirname "$0")/common.sh"
usage() { echo "usage: $(basename "$0") ID ENDPOINT [--no-verify] [--force]" >&2; exit 2; }
[ $# -ge 2 ] || usage
id=$1 endpoint=$2 verify=true force=false
shift 2
for option in "$@"; do
  case $option in
    --no-verify) verify=false ;;
    --force) force=true ;;
    *) usage ;;
  esac
done
request POST "/plan/$id/upload" -H 'Content-Type: application/json' \
  --data-binary "{\"endpoint\": \"$endpoint\", \"verify\": $verify, \"force\": $force}"
case $status in
  409)
    if [ "$(json 'bool(d.get("unflyable_reasons"))' < "$body_file")" = true ]; then
      echo "$(basename "$0"): refused, $(json 'd["detail"]' < "$body_file")" >&2
      exit 3
    fi
    fail ;;
  202) ;;
  *) fail ;;
esac
# the upload runs as an operation: follow it until it has an outcome (a radio link may take a
# while; the uploader gives up by itself on a stall or its deadline)
upload_id=$(json 'd["id"]' < "$body_file")
polls=$(( ${GCS_UPLOAD_WAIT_S:-600} * 5 ))
while [ "$(json 'd["status"]' < "$body_file")" = running ]; do
  if [ "$polls" -le 0 ]; then
    echo "$(basename "$0"): upload $upload_id still running after ${GCS_UPLOAD_WAIT_S:-600} s;" \
      "follow it at $GCS_URL/plan/$id/uploads/$upload_id" >&2
    exit 1
  fi
  polls=$((polls - 1))
  sleep 0.2
  request GET "/plan/$id/uploads/$upload_id"
  [ "$status" = 200 ] || fail
done
json '(lambda d: "upload %s %s: %s, %d items, %s%s%s" % (d["id"], d["status"], d["ack"] or "no ACK", d["items"], {True: "verified", False: "NOT verified", None: "not verified (not asked)"}[d["verified"]], ("\nerror: " + d["error"] + ("  (the vehicle may hold a partial mission)" if d["partial"] else "")) if d["error"] else "", "".join("\nforced although: " + r for r in d.get("forced_reasons") or [])))(d["upload"])' < "$body_file"
[ "$(json 'd["status"]' < "$body_file")" = succeeded ]
