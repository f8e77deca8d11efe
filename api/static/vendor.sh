#!/usr/bin/env bash
# Re-vendors the assets of /docs (Swagger UI) and /redoc (ReDoc) from the npm registry, so that
# the service's documentation pages work without an internet connection. Run from anywhere:
#     bash api/static/vendor.sh
# Versions are pinned here; change them, run this, and commit what it writes. npm checks each
# tarball against the registry's published integrity hash.
set -euo pipefail
SWAGGER_UI=swagger-ui-dist@5.36.0
REDOC=redoc@2.5.4

here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
npm pack --silent "$SWAGGER_UI" "$REDOC" >/dev/null

rm -rf "$here/swagger-ui" "$here/redoc"
mkdir -p "$here/swagger-ui" "$here/redoc" swagger redoc
tar xzf swagger-ui-dist-*.tgz -C swagger
tar xzf redoc-*.tgz -C redoc
for f in swagger-ui-bundle.js swagger-ui-bundle.js.LICENSE.txt swagger-ui.css \
         favicon-32x32.png LICENSE NOTICE; do
  cp "swagger/package/$f" "$here/swagger-ui/$f"
done
for f in bundles/redoc.standalone.js bundles/redoc.standalone.js.LICENSE.txt LICENSE; do
  cp "redoc/package/$f" "$here/redoc/$(basename "$f")"
done
# sourceMappingURL lines would make browsers' developer tools ask for files we do not ship
sed -i '/^\/\/# sourceMappingURL=/d' "$here/swagger-ui/swagger-ui-bundle.js" \
  "$here/redoc/redoc.standalone.js"
sed -i 's|/\*# sourceMappingURL=[^*]*\*/||' "$here/swagger-ui/swagger-ui.css"
printf '%s\n%s\n' "$SWAGGER_UI" "$REDOC" > "$here/VERSIONS"
echo "vendored $SWAGGER_UI and $REDOC into $here"
