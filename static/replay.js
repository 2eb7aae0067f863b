/* Admin replay of a recorded session: "Play all" plays the step clips one after the other. */
(function () {
  "use strict";
  document.addEventListener("DOMContentLoaded", function () {
    var button = document.getElementById("play-all");
    var videos = Array.prototype.slice.call(document.querySelectorAll("video[data-replay-step]"));
    if (!button || !videos.length) { return; }
    videos.forEach(function (video, k) {
      video.addEventListener("ended", function () {
        var next = videos[k + 1];
        if (next && button.dataset.playing === "1") {
          next.scrollIntoView({block: "center"});
          next.play();
        } else {
          button.dataset.playing = "";
        }
      });
    });
    button.addEventListener("click", function () {
      button.dataset.playing = "1";
      videos[0].scrollIntoView({block: "center"});
      videos[0].currentTime = 0;
      videos[0].play();
    });
  });
})();
