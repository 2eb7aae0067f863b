/* Small progressive enhancements for the participant pages; every page works without this file. */
(function () {
  "use strict";

  var FORM = "form#step-form";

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
    hideSendError();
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

  /* --- a failed submission: say so, keep the answers, offer to send again ------------------ */

  var REASONS = {
    "htmx:sendError": "The connection to the study server failed.",
    "htmx:timeout": "The study server did not answer in time.",
    "htmx:responseError": "The study server could not take it just now."
  };

  function showSendError(event) {
    var box = document.getElementById("send-error");
    var form = document.querySelector(FORM);
    if (!box || !form) { return; }
    if (form) { release(form); }
    var reason = box.querySelector("[data-send-error-reason]");
    if (reason) { reason.textContent = REASONS[event.type] || REASONS["htmx:sendError"]; }
    box.hidden = false;
    box.setAttribute("role", "alert");  /* announced now, not while it was hidden */
    box.scrollIntoView({block: "center"});
    var retry = box.querySelector("[data-retry]");
    if (retry) { retry.focus(); }
  }

  function hideSendError() {
    var box = document.getElementById("send-error");
    if (box) { box.hidden = true; }
  }

  Object.keys(REASONS).forEach(function (name) {
    document.addEventListener(name, showSendError);
  });

  /* A response that is not one of our pages (a proxy's error page, say) is never swapped in:
     it would blank the page. It counts as a failed send. */
  document.addEventListener("htmx:beforeSwap", function (event) {
    var xhr = event.detail.xhr;
    if (event.detail.shouldSwap && xhr && xhr.responseText.indexOf('id="page"') === -1) {
      event.detail.shouldSwap = false;
      showSendError({type: "htmx:responseError"});
    }
  });

  document.addEventListener("click", function (event) {
    var retry = event.target.closest && event.target.closest("[data-retry]");
    if (!retry) { return; }
    var form = document.querySelector(FORM);
    hideSendError();
    if (form) { release(form); form.requestSubmit(); }
  });

  /* --- answers kept in this tab until the page is answered (reload, failed send) ------------ */

  function draftKey(form) {
    var position = form.querySelector("input[name=position]");
    var kind = form.querySelector("input[name=kind]");
    if (!position || !kind) { return null; }
    return "implied-draft:" + window.location.pathname + ":" + position.value + ":" + kind.value;
  }

  function storage() {
    try { return window.sessionStorage; } catch (e) { return null; }
  }

  function saveDraft(form) {
    var key = draftKey(form), store = storage();
    if (!key || !store) { return; }
    var values = {};
    form.querySelectorAll("input, textarea, select").forEach(function (el) {
      if (!el.name || el.type === "hidden" || el.type === "submit") { return; }
      if (el.type === "radio" || el.type === "checkbox") {
        if (el.checked) { values[el.name] = el.value; }
      } else if (el.value) {
        values[el.name] = el.value;
      }
    });
    try { store.setItem(key, JSON.stringify(values)); } catch (e) { /* full or disabled */ }
  }

  /* Put back what this tab had entered on this very page; drafts of other pages are dropped. */
  function restoreDraft(form) {
    var key = draftKey(form), store = storage();
    if (!key || !store) { return; }
    var prefix = "implied-draft:" + window.location.pathname + ":";
    for (var i = store.length - 1; i >= 0; i--) {
      var other = store.key(i);
      if (other && other.indexOf(prefix) === 0 && other !== key) { store.removeItem(other); }
    }
    var values;
    try { values = JSON.parse(store.getItem(key) || "{}"); } catch (e) { values = {}; }
    Object.keys(values).forEach(function (name) {
      var fields = Array.prototype.filter.call(form.elements, function (el) {
        return el.name === name;
      });
      if (!fields.length) { return; }
      var first = fields[0];
      if (first.type === "radio" || first.type === "checkbox") {  /* the draft beats a default */
        fields.forEach(function (el) { el.checked = el.value === values[name]; });
      } else if (!first.value) {
        first.value = values[name];
      }
    });
  }

  document.addEventListener("change", function (event) {
    var form = event.target.closest && event.target.closest(FORM);
    if (form) { saveDraft(form); }
  });
  document.addEventListener("input", function (event) {
    var form = event.target.closest && event.target.closest(FORM);
    if (form && event.target.type !== "radio") { saveDraft(form); }
  });

  /* --- "Mark the rest as ..." (only when the study enables label shortcuts) ------------------- */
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
    var form = list.closest(FORM);
    if (form) { saveDraft(form); }
  }

  /* --- pictures: enlarge inside the page (a dialog), never in a new tab ---------------------- */
  function zoomDialog() {
    var dialog = document.getElementById("zoom");
    if (dialog) { return dialog; }
    dialog = document.createElement("dialog");
    dialog.id = "zoom";
    dialog.className = "zoom";
    dialog.setAttribute("aria-labelledby", "zoom-title");
    dialog.innerHTML = '<div class="zoom-bar"><h2 id="zoom-title"></h2>' +
      '<button type="button" class="secondary" data-zoom-close>Close</button></div>' +
      '<p class="zoom-pan hint">Drag or swipe sideways to see the whole table.</p>' +
      '<div class="zoom-frame"><img alt=""></div>';
    dialog.querySelector("[data-zoom-close]").addEventListener("click", function () {
      dialog.close();
    });
    dialog.addEventListener("click", function (event) {  /* a click beside the picture */
      if (event.target === dialog) { dialog.close(); }
    });
    document.body.appendChild(dialog);
    return dialog;
  }

  document.addEventListener("click", function (event) {
    var link = event.target.closest && event.target.closest("a[data-zoom]");
    if (!link || typeof HTMLDialogElement === "undefined") { return; }
    event.preventDefault();
    var source = link.querySelector("img");
    var dialog = zoomDialog();
    var img = dialog.querySelector("img");
    img.src = link.getAttribute("href");
    img.alt = source ? source.alt : "";
    dialog.querySelector("#zoom-title").textContent = link.dataset.zoom;
    dialog.returnFocusTo = link;
    dialog.showModal();
    dialog.querySelector("[data-zoom-close]").focus();
  });
  document.addEventListener("close", function (event) {
    if (event.target.id === "zoom" && event.target.returnFocusTo) {
      event.target.returnFocusTo.focus();
    }
  }, true);

  /* --- invoker buttons (commandfor / command) where the browser predates them ---------------- */
  if (typeof HTMLButtonElement !== "undefined" && !("command" in HTMLButtonElement.prototype)) {
    document.addEventListener("click", function (event) {
      var button = event.target.closest && event.target.closest("button[commandfor]");
      var target = button && document.getElementById(button.getAttribute("commandfor"));
      if (!target || typeof target.showModal !== "function") { return; }
      var command = button.getAttribute("command");
      if (command === "show-modal") { target.showModal(); }
      else if (command === "close") { target.close(); }
    });
  }

  /* --- after a swap: focus the new page's heading and announce it ---------------------------- */
  function announce(root) {
    var main = document.getElementById("main");
    if (!main) { return; }
    var target = main.querySelector("#error") || main.querySelector("#notice") ||
      main.querySelector("h1");
    if (target) {
      if (!target.hasAttribute("tabindex")) { target.setAttribute("tabindex", "-1"); }
      /* no scroll: the swap showed the page from its top (panel and pictures first on a phone) */
      target.focus({preventScroll: true});
    }
    var live = document.getElementById("announcer");
    var heading = main.querySelector("h1");
    if (live && heading) {
      var where = document.querySelector(".progress-text");
      var text = spokenText(heading);
      if (where) { text += ". " + where.textContent.replace(/\s+/g, " ").trim(); }
      live.textContent = "";
      window.setTimeout(function () { live.textContent = text; }, 50);
    }
  }

  /* An element's words as a screen reader says them: without its aria-hidden parts (the a/b/c/d
     badges), so the announcement is "What do you do next?", not "aWhat do you do next?". */
  function spokenText(element) {
    var copy = element.cloneNode(true);
    copy.querySelectorAll("[aria-hidden=true]").forEach(function (e) { e.remove(); });
    return copy.textContent.replace(/\s+/g, " ").trim();
  }

  /* --- a label left out: the browser's check stops at its radio; show the whole card instead --- */
  document.addEventListener("invalid", function (event) {
    var row = event.target.closest && event.target.closest("fieldset.label-row, fieldset.field");
    var form = event.target.form;
    if (!row || !form || form.dataset.invalidShown) { return; }
    form.dataset.invalidShown = "1";  /* the first one only: the browser reports it */
    window.setTimeout(function () { delete form.dataset.invalidShown; }, 0);
    form.querySelectorAll(".label-row.unanswered").forEach(function (r) {
      r.classList.remove("unanswered");
    });
    row.classList.add("unanswered");
    row.scrollIntoView({block: "center"});
  }, true);
  document.addEventListener("change", function (event) {
    var row = event.target.closest && event.target.closest(".unanswered");
    if (row) { row.classList.remove("unanswered"); }
  });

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
    var form = document.querySelector(FORM);
    if (form && (root === document || root.contains(form))) { restoreDraft(form); }
  }

  document.addEventListener("DOMContentLoaded", function () { enhance(document); });
  document.addEventListener("htmx:load", function (event) {
    if (event.detail.elt !== document.body) { enhance(event.detail.elt); }
  });
  document.addEventListener("htmx:afterSettle", function (event) {
    if (event.detail.elt && event.detail.elt.id === "page") { announce(event.detail.elt); }
  });
})();
