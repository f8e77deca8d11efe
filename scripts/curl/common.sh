# Shared by the curl scripts: the service URL, the API key, JSON field access, error reporting.
# GCS_URL (default http://127.0.0.1:8000) and GCS_API_KEY (optional) come from the environment.
GCS_URL=${GCS_URL:-http://127.0.0.1:8000}
GCS_URL=${GCS_URL%/}
auth=()
if [ -n "${GCS_API_KEY:-}" ]; then auth=(-H "X-API-Key: $GCS_API_KEY"); fi

# request METHOD PATH [curl args...]: the body goes to $body_file, the status to $status.
body_file=$(mktemp)
trap 'rm -f "$body_file"' EXIT
request() {
  local method=$1 path=$2
  shift 2
  status=$(curl -sS -X "$method" "${auth[@]}" -o "$body_file" -w '%{http_code}' "$@" \
    "$GCS_URL$path") || { echo "$(basename "$0"): cannot reach $GCS_URL" >&2; exit 2; }
}

# json EXPR < document: a Python expression over the parsed document `d`.
json() {
  python3 -c 'import json, sys; d = json.load(sys.stdin); v = eval(sys.argv[1]); print(v if isinstance(v, str) else json.dumps(v))' "$1"
}

# fail: print the service's reason (a problem document: detail, every invalid field) and exit 1.
fail() {
  local detail
  detail=$(json '"; ".join([d.get("detail") or d.get("title") or str(d)] + [".".join(map(str, e["loc"])) + ": " + e["msg"] for e in d.get("errors") or []][1:]) + ("  [request %s]" % d["request_id"] if d.get("request_id") else "")' \
    < "$body_file" 2>/dev/null) || detail=$(cat "$body_file")
  echo "$(basename "$0"): HTTP $status: $detail" >&2
  exit 1
}
