/* The calibration page: poll its progress while it runs, reload once it has ended. */
(function () {
  "use strict";
  var card = document.getElementById("calibration-card");
  if (!card || card.dataset.active !== "1") return;
  function poll() {
    fetch(card.dataset.progressUrl, { credentials: "same-origin" })
      .then(function (r) { return r.json(); })
      .then(function (p) {
        var percent = p.percent || 0;
        document.getElementById("calibration-bar").style.width = percent + "%";
        var text = percent + " %";
        if (p.stage) text += " · stage " + p.stage;
        if (p.phase === "fit" && p.evaluations) {
          text += " · fit: " + p.evaluations + " simulations";
          if (p.budget) text += " of at most " + p.budget;
        } else if (p.evaluations) text += " · " + p.evaluations + " simulations";
        document.getElementById("calibration-text").textContent = text;
        card.dataset.percent = String(percent);
        if (p.status === "done" || p.status === "failed") window.location.reload();
        else window.setTimeout(poll, 500);
      })
      .catch(function () { window.setTimeout(poll, 2000); });
  }
  poll();
})();
