#!/usr/bin/env bash
# Usage: upload.sh ID ENDPOINT [--no-verify]
# Upload a finished job's mission over MAVLink (e.g. ENDPOINT udpout:127.0.0.1:14550), read it
# back and compare unless --no-verify, and print the recorded outcome. Exit 0 when the vehicle
# accepted (and the read-back matched). Environment: GCS_URL, GCS_API_KEY.
set -euo pipefail
. "$(dirname "$0")/common.sh"
if [ $# -lt 2 ] || [ $# -gt 3 ] || { [ $# -eq 3 ] && [ "$3" != --no-verify ]; }; then
  echo "usage: $(basename "$0") ID ENDPOINT [--no-verify]" >&2
  exit 2
fi
verify=true
[ $# -eq 3 ] && verify=false
request POST "/plan/$1/upload" -H 'Content-Type: application/json' \
  --data-binary "{\"endpoint\": \"$2\", \"verify\": $verify}"
case $status in
  200|502|504)
    json '(lambda d: "upload %s %s: %s, %d items, %s%s" % (d["id"], d["status"], d["ack"] or "no ACK", d["items"], {True: "verified", False: "NOT verified", None: "not verified (not asked)"}[d["verified"]], ("\nerror: " + d["error"] + ("  (the vehicle may hold a partial mission)" if d["partial"] else "")) if d["error"] else ""))(d.get("upload", d))' < "$body_file"
    [ "$status" = 200 ] ;;
  *) fail ;;
esac
