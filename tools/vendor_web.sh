#!/usr/bin/env bash
# Rebuild the live page's vendored libraries (src/armpose_gpu/app/web/vendor) from the npm registry:
#   uPlot 1.6.32 (MIT): its own minified build, as published;
#   three.js 0.187.0 (MIT) with OrbitControls: the classes the page uses, bundled and minified by
#   esbuild into one script that defines the global THREE (three ships no such build any more).
# The server serves them from /static; nothing is fetched from a CDN at run time.
set -euo pipefail
out="$(cd "$(dirname "$0")/.." && pwd)/src/armpose_gpu/app/web/vendor"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
npm init -y >/dev/null
npm install --no-audit --no-fund uplot@1.6.32 three@0.187.0 esbuild@0.25 >/dev/null
cp node_modules/uplot/dist/uPlot.iife.min.js node_modules/uplot/dist/uPlot.min.css "$out/"
cp node_modules/uplot/LICENSE "$out/uPlot.LICENSE"
cat > entry.js <<'JS'
export {
  Scene, PerspectiveCamera, WebGLRenderer, Group, Mesh, CylinderGeometry, SphereGeometry, BoxGeometry,
  MeshLambertMaterial, MeshBasicMaterial, LineBasicMaterial, BufferGeometry, LineSegments, Float32BufferAttribute,
  GridHelper, AmbientLight, DirectionalLight, Vector3, Quaternion, Matrix4, Color, DoubleSide,
} from "three";
export { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
JS
npx esbuild entry.js --bundle --minify --format=iife --global-name=THREE --legal-comments=eof --outfile="$out/three.min.js"
cp node_modules/three/LICENSE "$out/three.LICENSE"
echo "vendored into $out"
