/* Small progressive enhancements for the participant pages; every page works without this file. */
(function () {
  "use strict";

  /* Stamp the browser time of the answer into a hidden client_time field, if the form has one. */
  function stampTime(form) {
    var field = form.querySelector('input[name="client_time"]');
    if (field) { field.value = new Date().toISOString(); }
  }

  /* Guard against double clicks: the second submit of a form in flight is ignored. */
  document.addEventListener("submit", function (event) {
    var form = event.target;
    if (form.dataset.submitting === "1") {
      event.preventDefault();
      event.stopPropagation();
      return;
    }
    stampTime(form);
    form.dataset.submitting = "1";
    window.setTimeout(function () {
      form.querySelectorAll("button[type=submit]").forEach(function (b) { b.disabled = true; });
    }, 0);
    /* If the network fails and the page stays, let the participant try again. */
    window.setTimeout(function () { release(form); }, 10000);
  }, true);

  function release(form) {
    form.dataset.submitting = "";
    form.querySelectorAll("button[type=submit]").forEach(function (b) { b.disabled = false; });
  }

  document.addEventListener("htmx:afterRequest", function (event) {
    var form = event.target.closest && event.target.closest("form");
    if (form) { release(form); }
  });

  /* "Mark the rest as ..." buttons for a list of accept/reject pairs; they fill unanswered rows only. */
  function addBulkButtons(root) {
    root.querySelectorAll("[data-label-list][data-shortcuts]").forEach(function (list) {
      if (list.dataset.bulkReady) { return; }
      list.dataset.bulkReady = "1";
      var bar = document.createElement("div");
      bar.className = "bulk";
      [["accept", "Mark the rest acceptable"], ["reject", "Mark the rest not acceptable"]]
        .forEach(function (pair) {
          var button = document.createElement("button");
          button.type = "button";
          button.className = "secondary";
          button.textContent = pair[1];
          button.addEventListener("click", function () { fillUnanswered(list, pair[0]); });
          bar.appendChild(button);
        });
      list.parentNode.insertBefore(bar, list);
    });
  }

  function fillUnanswered(list, value) {
    list.querySelectorAll(".label-row").forEach(function (row) {
      if (row.querySelector("input:checked")) { return; }
      var input = row.querySelector('input[value="' + value + '"]');
      if (input) { input.checked = true; }
    });
  }

  /* Follow the completion redirect also when the page arrived by an htmx swap (no <head> refresh). */
  function scheduleRedirect(root) {
    var target = root.querySelector("[data-redirect-url]");
    if (!target || target.dataset.scheduled) { return; }
    target.dataset.scheduled = "1";
    var seconds = parseInt(target.dataset.redirectSeconds || "10", 10);
    window.setTimeout(function () { window.location.assign(target.dataset.redirectUrl); },
      seconds * 1000);
  }

  function enhance(root) {
    addBulkButtons(root);
    scheduleRedirect(root);
  }

  document.addEventListener("DOMContentLoaded", function () { enhance(document); });
  document.addEventListener("htmx:load", function (event) { enhance(event.detail.elt); });
})();
