#!/usr/bin/env bash
# Vendors Leaflet from the npm registry into the operator's page (api/page/vendor/leaflet), so
# that the page needs no CDN and no build step: the service serves these files itself.
#     scripts/vendor-leaflet.sh            (from anywhere; needs npm and tar)
# The version is pinned here; to move it, change LEAFLET, run this, check the page (make test
# runs its browser tests) and commit what it writes. `npm pack` checks the tarball against the
# registry's published integrity hash; the hash is recorded in VERSION beside the files.
set -euo pipefail
LEAFLET=leaflet@1.9.4

root=$(cd "$(dirname "$0")/.." && pwd)
dest="$root/api/page/vendor/leaflet"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
integrity=$(npm pack --silent --json "$LEAFLET" | python3 -c \
  'import json, sys; print(json.load(sys.stdin)[0]["integrity"])')
tar xzf leaflet-*.tgz

rm -rf "$dest"
mkdir -p "$dest/images"
cp package/dist/leaflet.js package/dist/leaflet.css package/LICENSE "$dest/"
cp package/dist/images/*.png "$dest/images/"
# a sourceMappingURL line would make browsers' developer tools ask for a file we do not ship
sed -i '/^\/\/# sourceMappingURL=/d' "$dest/leaflet.js"
printf '%s\n%s\n' "$LEAFLET" "$integrity" > "$dest/VERSION"
echo "vendored $LEAFLET ($integrity) into ${dest#"$root"/}"
