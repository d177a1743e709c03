/* Loopcheck pages: plots from embedded figure JSON, live progress, sortable tables,
   signal fields per function. No framework, no network beyond this server. */
(function () {
  "use strict";

  // One config for every figure (assessment.plots.PLOTLY_CONFIG, put in the page).
  function plotlyConfig() {
    var source = document.getElementById("plotly-config");
    return source ? JSON.parse(source.textContent) : { displaylogo: false, showSendToCloud: false };
  }
  window.loopcheckPlotlyConfig = plotlyConfig;

  function drawFigure(el, figure) {
    if (!window.Plotly || !figure) return;
    // The page's boxes set the size: drop a fixed size the figure may carry.
    var layout = Object.assign({}, figure.layout || {}, { autosize: true });
    delete layout.height;
    delete layout.width;
    window.Plotly.react(el, figure.data || [], layout, plotlyConfig())
      .then(function () {
        // Points actually drawn (plotly decodes the typed arrays of the JSON into _fullData).
        el.dataset.points = String((el._fullData || []).reduce(function (n, trace) {
          return n + ((trace.x && trace.x.length) || 0);
        }, 0));
        el.dataset.drawn = "1";
        if (el.dataset.printImage) printImage(el);
      });
  }

  // A still picture of a figure for printing: a printed page gets neither plotly's live
  // layout (it is laid out for the screen's box) nor a WebGL canvas (3-D charts print blank).
  function printImage(el) {
    var width = 1000, height = Math.round(width * el.clientHeight / Math.max(1, el.clientWidth));
    window.Plotly.toImage(el, { format: "png", width: width, height: height, scale: 1 })
      .then(function (url) {
        var img = el.parentNode.querySelector("img.print-image[data-for='" + el.id + "']");
        if (!img) {
          img = document.createElement("img");
          img.className = "print-image";
          img.dataset.for = el.id;
          img.alt = "printable picture of the figure above";
          el.parentNode.insertBefore(img, el.nextSibling);
        }
        img.src = url;
        el.dataset.printReady = "1";
      });
  }

  // The figures in view are drawn at once; those below the fold one per idle moment after,
  // so the page answers (scrolls, sorts) between them.
  function drawEmbedded() {
    var later = [];
    document.querySelectorAll("[data-figure]").forEach(function (el) {
      var source = document.getElementById(el.dataset.figure);
      if (!source) return;
      var draw = function () { drawFigure(el, JSON.parse(source.textContent)); };
      if (el.getBoundingClientRect().top < window.innerHeight) draw(); else later.push(draw);
    });
    var idle = window.requestIdleCallback || function (fn) { return window.setTimeout(fn, 30); };
    function next() {
      var draw = later.shift();
      if (!draw) return;
      draw();
      idle(next, { timeout: 300 });
    }
    idle(next, { timeout: 300 });
  }

  // Step response of another scenario: fetch its figure (downsampled on the server).
  function showScenario(index) {
    var select = document.getElementById("scenario-select");
    var el = document.getElementById("plot-step");
    if (!select || !el) return;
    select.value = String(index);
    var url = select.dataset.url.replace(/\/scenarios\/0\//, "/scenarios/" + index + "/");
    el.dataset.drawn = "0";
    fetch(url, { credentials: "same-origin" })
      .then(function (r) { return r.json(); })
      .then(function (fig) { drawFigure(el, fig); el.scrollIntoView({ behavior: "smooth", block: "center" }); });
  }

  function wireScenarioLinks() {
    var select = document.getElementById("scenario-select");
    if (select) select.addEventListener("change", function () { showScenario(select.value); });
    document.addEventListener("click", function (ev) {
      var link = ev.target.closest("[data-show-scenario]");
      if (!link) return;
      ev.preventDefault();
      showScenario(link.dataset.showScenario);
    });
  }

  // Live progress: poll the JSON endpoint while any shown assessment is active.
  function formatProgress(p) {
    if (!p.n_total) return p.status === "queued" ? "queued" : "—";
    var text = p.n_done + " of " + p.n_total + " scenarios · " + p.percent + " %";
    if (p.summary && p.summary.text) text += " · " + p.summary.text;
    if (p.time_left_s !== null && p.time_left_s !== undefined) text += " · " + Math.round(p.time_left_s) + " s left";
    if (p.stalled) text += " · not moving: lost tasks are sent again";
    return text;
  }

  function pollProgress() {
    var nodes = Array.prototype.slice.call(document.querySelectorAll("[data-assessment][data-active='1']"));
    if (!nodes.length) return;
    var ids = nodes.map(function (n) { return n.dataset.assessment; });
    fetch("/progress.json?ids=" + ids.join(","), { credentials: "same-origin" })
      .then(function (r) { return r.json(); })
      .then(function (body) {
        var reload = false;
        body.assessments.forEach(function (p) {
          document.querySelectorAll("[data-assessment='" + p.id + "']").forEach(function (node) {
            var bar = node.querySelector(".progress .bar span");
            if (bar) bar.style.width = p.percent + "%";
            var text = node.querySelector("[data-field='text']");
            if (text) text.textContent = formatProgress(p);
            var status = node.querySelector("[data-field='status']");
            if (status) { status.textContent = p.status.charAt(0).toUpperCase() + p.status.slice(1); status.className = "status " + p.status; }
            var active = ["queued", "running", "summarizing"].indexOf(p.status) >= 0;
            node.dataset.active = active ? "1" : "0";
            if (!active && node.dataset.reloadWhenDone) reload = true;
          });
        });
        if (reload) window.location.reload();
        else window.setTimeout(pollProgress, 1000);
      })
      .catch(function () { window.setTimeout(pollProgress, 3000); });
  }

  // Sortable tables: each header with data-sort holds a button (reachable by keyboard); the
  // header's aria-sort says the order, which the stylesheet shows as an arrow. Cells carry
  // data-v; empty values sort last in both directions.
  function sortBy(table, th, col) {
    var asc = th.getAttribute("aria-sort") !== "ascending";
    table.querySelectorAll("th[aria-sort]").forEach(function (o) { o.removeAttribute("aria-sort"); });
    th.setAttribute("aria-sort", asc ? "ascending" : "descending");
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var va = a.cells[col].dataset.v, vb = b.cells[col].dataset.v;
      var na = va === "" || va === undefined ? NaN : parseFloat(va);
      var nb = vb === "" || vb === undefined ? NaN : parseFloat(vb);
      if (isNaN(na) && isNaN(nb)) return 0;
      if (isNaN(na)) return 1;
      if (isNaN(nb)) return -1;
      return asc ? na - nb : nb - na;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  }

  function wireSorting() {
    document.querySelectorAll("table.sortable").forEach(function (table) {
      table.querySelectorAll("thead th").forEach(function (th, col) {
        if (!th.dataset.sort) return;
        var button = document.createElement("button");
        button.type = "button";
        button.className = "sort";
        while (th.firstChild) button.appendChild(th.firstChild);
        th.appendChild(button);
        th.classList.add("can-sort");
        // On the header: a click anywhere in it (a header is taller than its button when its
        // neighbours wrap), and Enter or Space on the button, which clicks it.
        th.addEventListener("click", function () { sortBy(table, th, col); });
      });
    });
  }

  // A checkbox with data-toggle-class sets that class on the element named by data-target.
  function wireToggles() {
    document.querySelectorAll("input[data-toggle-class]").forEach(function (box) {
      var target = document.getElementById(box.dataset.target);
      if (!target) return;
      function update() { target.classList.toggle(box.dataset.toggleClass, box.checked); }
      box.addEventListener("change", update);
      update();
    });
  }

  // Signal forms: show the parameters of the chosen function only.
  function wireSignals() {
    document.querySelectorAll("[data-signal]").forEach(function (box) {
      var select = box.querySelector("select[name$='function']");
      if (!select) return;
      function update() {
        box.querySelectorAll("[data-functions]").forEach(function (field) {
          var on = field.dataset.functions.split(" ").indexOf(select.value) >= 0;
          field.style.display = on ? "" : "none";
        });
      }
      select.addEventListener("change", update);
      update();
    });
  }

  // Forms that destroy something ask first (data-confirm holds the question).
  function wireConfirms() {
    document.addEventListener("submit", function (ev) {
      var form = ev.target.closest("form[data-confirm]");
      if (form && !window.confirm(form.dataset.confirm)) ev.preventDefault();
    });
  }

  document.addEventListener("DOMContentLoaded", function () {
    var summary = document.querySelector("[data-focus-on-load]");
    if (summary) summary.focus();
    wireConfirms();
    wireScenarioLinks();
    wireSorting();
    wireToggles();
    wireSignals();
    drawEmbedded();
    window.setTimeout(pollProgress, 500);
  });
})();
