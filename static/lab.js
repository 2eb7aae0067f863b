// The lab console (app/lab/console.py): polls its live part, posts taps, reads the button box.
(function () {
  "use strict";
  var root = document.getElementById("lab-console");
  if (!root) { return; }
  var base = root.dataset.root + "/admin/lab/" + root.dataset.session;
  var csrf = root.dataset.csrf;
  var picture = root.dataset.picture;
  var accept = root.dataset.acceptKeys.split("\u001f");
  var reject = root.dataset.rejectKeys.split("\u001f");
  var live = document.getElementById("lab-live");
  var errorBox = document.getElementById("lab-error");

  function stamp() {
    var part = live.querySelector(".lab-live");
    return part ? part.dataset.stamp : "";
  }

  function showError(text) {
    errorBox.textContent = text || "";
    errorBox.hidden = !text;
  }

  function refresh() {
    return fetch(base + "/live?picture=" + picture + "&since=" + stamp(), {credentials: "same-origin"})
      .then(function (r) { if (r.status === 200) { return r.text().then(function (html) { live.innerHTML = html; }); } })
      .catch(function () {});
  }

  function post(url, data) {
    data.append("csrf_token", csrf);
    return fetch(url, {method: "POST", body: data, credentials: "same-origin",
                       headers: {"X-Lab-Console": "1", "X-CSRF-Token": csrf}})
      .then(function (r) {
        return r.json().then(function (body) {
          showError(r.ok ? "" : (body.detail || ("refused: " + r.status)));
          return refresh();
        });
      });
  }

  document.addEventListener("submit", function (event) {
    var form = event.target;
    if (!form.hasAttribute("data-lab-post")) { return; }
    event.preventDefault();
    if (form.dataset.confirm && !window.confirm(form.dataset.confirm)) { return; }
    var data = new FormData(form);
    data.delete("csrf_token");
    if (form.hasAttribute("data-stamp-time")) { data.append("client_time", new Date().toISOString()); }
    post(form.getAttribute("action"), data);  // (form.action is the input named "action")
    if (form.querySelector("textarea")) { form.reset(); }
  });

  // The button box types a key per press: each keydown is one press (no debounce), sent in the
  // order pressed (one at a time, so a double press cannot arrive swapped).
  var pressed = Promise.resolve();
  document.addEventListener("keydown", function (event) {
    if (event.target && (event.target.tagName === "TEXTAREA" || event.target.tagName === "INPUT")) { return; }
    var button = accept.indexOf(event.key) >= 0 ? "accept" : reject.indexOf(event.key) >= 0 ? "reject" : null;
    if (!button || event.repeat) { return; }
    event.preventDefault();
    var data = new FormData();
    data.append("button", button);
    data.append("key", event.key);
    data.append("client_time", new Date(performance.timeOrigin + event.timeStamp).toISOString());
    pressed = pressed.then(function () { return post(base + "/press", data); })
      .catch(function () { showError("A button press (" + event.key + ") could not be sent: is the server reachable?"); });
  });

  window.setInterval(refresh, 500);
}());
