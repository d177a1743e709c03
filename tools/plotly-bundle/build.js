// Builds the partial plotly.js bundle with the esbuild settings plotly.js itself uses
// (node build.js OUTFILE). The version comes from the installed plotly.js.
const esbuild = require("esbuild");
const { environmentPlugin } = require("esbuild-plugin-environment");
const { glsl } = require("esbuild-plugin-glsl");
const InlineCSSPlugin = require("esbuild-plugin-inline-css");
const version = require("plotly.js/package.json").version;

const outfile = process.argv[2];
if (!outfile) {
  console.error("usage: node build.js OUTFILE");
  process.exit(2);
}
esbuild
  .build({
    entryPoints: [`${__dirname}/entry.js`],
    outfile,
    format: "iife",
    globalName: "Plotly",
    bundle: true,
    minify: true,
    sourcemap: false,
    plugins: [InlineCSSPlugin(), glsl({ minify: true }), environmentPlugin({ NODE_DEBUG: false })],
    alias: { regl: "@plotly/regl", stream: "stream-browserify" },
    define: { global: "window", "define.amd": "false" },
    target: "es2016",
    logLevel: "warning",
    banner: {
      js: `/* plotly.js v${version} (partial: scatter, bar, scatter3d) | MIT License, Copyright Plotly, Inc. */`,
    },
  })
  .catch(() => process.exit(1));
