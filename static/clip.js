/* Motion clips on the feedback page (issue 15): the After picture turns into the step's clip,
   played once, muted, with a replay button. The stills stay without JavaScript, with
   prefers-reduced-motion, and (silently) when the clip cannot be loaded. */
(function () {
  "use strict";

  var RETRIES = 2;  /* asks after a failed clip, RETRY_MS apart and then twice that */
  var RETRY_MS = 2500;

  function reducedMotion() {
    return !!(window.matchMedia && window.matchMedia("(prefers-reduced-motion: reduce)").matches);
  }

  function setup(root) {
    if (!root.querySelectorAll) { return; }
    root.querySelectorAll("video[data-clip]").forEach(function (video) {
      if (video.dataset.clipReady || reducedMotion()) { return; }
      video.dataset.clipReady = "1";
      var figure = video.closest("figure") || video.parentNode;
      var still = figure.querySelector("a") || figure.querySelector("img");
      var stillImg = figure.querySelector("img");
      var url = video.dataset.clip;
      var loading = figure.querySelector("[data-clip-loading]");
      var replay = document.createElement("button");
      replay.type = "button";
      replay.className = "secondary replay";
      replay.textContent = "Replay the step";
      replay.hidden = true;
      video.insertAdjacentElement("afterend", replay);

      if (/\.webp$/.test(url)) {
        animatedPicture(stillImg, url, replay, video.getAttribute("poster"), loading);
        return;
      }

      var tries = 0;
      function fallBack() {
        video.hidden = true;
        replay.hidden = true;
        showLoading(loading, false);
        if (still) { still.hidden = false; }
        figure.classList.remove("playing-clip");
        /* A busy server answers "not ready yet" after its wait bound and goes on rendering the
           clip into its cache: ask again a little later, keeping the still until it can play. */
        if (tries < RETRIES) {
          tries += 1;
          window.setTimeout(retry, RETRY_MS * tries);
        }
      }
      function retry() {
        video.addEventListener("canplay", function () {
          if (still) { still.hidden = true; }
          video.hidden = false;
          figure.classList.add("playing-clip");
          whenInView(video, play);
        }, {once: true});
        video.src = url + (url.indexOf("?") < 0 ? "?" : "&") + "try=" + tries;
        video.load();
      }
      function play() {
        var started = video.play();
        if (started && started.catch) {
          started.catch(function () {  /* autoplay refused: offer the button, unless it failed */
            if (!video.error && !video.hidden) { replay.hidden = false; }
          });
        }
      }
      video.addEventListener("error", fallBack);
      video.addEventListener("ended", function () { replay.hidden = false; });
      video.addEventListener("waiting", function () { showLoading(loading, true); });
      video.addEventListener("playing", function () { showLoading(loading, false); });
      replay.addEventListener("click", function () {
        replay.hidden = true;
        video.currentTime = 0;
        play();
      });
      video.muted = true;
      video.hidden = false;
      if (still) { still.hidden = true; }
      figure.classList.add("playing-clip");
      showLoading(loading, true);
      video.preload = "auto";  /* fetch it now, even while it waits to be scrolled into view */
      video.src = url;  /* the poster (the Before picture) shows until the clip can play */
      whenInView(video, play);  /* the clip box itself: the figure also holds a phone's legend */
    });
  }

  /* The "Loading the step…" sign over the clip box (it overlays the box: nothing moves). */
  function showLoading(loading, on) {
    if (loading) { loading.hidden = !on; }
  }

  /* Run `start` once most of `element` is on screen, so a clip below the fold (a phone) does not
     end before anyone has scrolled to it. */
  function whenInView(element, start) {
    if (!("IntersectionObserver" in window)) { start(); return; }
    var observer = new IntersectionObserver(function (entries) {
      if (entries.some(function (e) { return e.isIntersecting; })) {
        observer.disconnect();
        start();
      }
    }, {threshold: 0.6});
    observer.observe(element);
  }

  /* Where the server has no H.264 encoder the clip is an animated WebP shown in the still's place. */
  /* Until it has arrived the still shows the Before picture (`poster`), so it never jumps back. */
  function animatedPicture(img, url, replay, poster, loading) {
    if (!img) { return; }
    var still = img.src;
    var plays = 0;
    function show() {
      var next = new Image();
      next.onload = function () {
        showLoading(loading, false);
        img.src = next.src;
        window.setTimeout(function () { replay.hidden = false; }, 2600);
      };
      next.onerror = function () { showLoading(loading, false); img.src = still; replay.hidden = true; };
      plays += 1;
      showLoading(loading, true);
      next.src = plays > 1 ? url + "?play=" + plays : url;
    }
    replay.addEventListener("click", function () { replay.hidden = true; show(); });
    if (poster) { img.src = poster; }
    whenInView(img, show);
  }

  document.addEventListener("DOMContentLoaded", function () { setup(document); });
  document.addEventListener("htmx:load", function (event) { setup(event.detail.elt); });
})();
