// The plotly.js the pages use: the core (scatter) and the traces Loopcheck draws.
var Plotly = require("plotly.js/lib/core");

Plotly.register([
  require("plotly.js/lib/bar"), // compare: eta per scenario
  require("plotly.js/lib/scatter3d"), // eta over three parameters
  require("plotly.js/lib/splom"), // eta over more than three parameters
]);

module.exports = Plotly;
