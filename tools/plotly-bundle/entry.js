// The plotly.js the pages use: the core (scatter) and the traces Loopcheck draws.
var Plotly = require("plotly.js/lib/core");

// More than three scenario parameters are drawn as a matrix of plain scatters, not a splom:
// the report inlines this bundle and stays under 2 MB.
Plotly.register([
  require("plotly.js/lib/bar"), // compare: eta per scenario
  require("plotly.js/lib/scatter3d"), // eta over the optimal Kp, Ti, Td and over three parameters
]);

module.exports = Plotly;
