/* cmcfit report: record every script error, failed load and console.error of the page in
   window.cmcfitReport.errors (read by the browser test), before anything else runs. */
(function () {
  'use strict';
  var R = window.cmcfitReport = { errors: [], drawn: 0, pending: 0, ready: false };
  function record(msg) {
    R.errors.push(String(msg));
    var s = document.getElementById('cmcfit-status');
    if (s) { s.setAttribute('data-errors', String(R.errors.length)); }
  }
  R.record = record;
  window.addEventListener('error', function (e) {
    var t = e.target;
    if (t && t !== window && (t.src || t.href)) {
      record('failed to load ' + (t.src || t.href));
    } else {
      record((e.message || 'script error') + (e.filename ? ' at ' + e.filename + ':' +
        e.lineno : ''));
    }
  }, true);
  window.addEventListener('unhandledrejection', function (e) {
    var r = e.reason;
    record('unhandled rejection: ' + (r && r.stack ? r.stack : r));
  });
  var original = console.error;
  console.error = function () {
    record(Array.prototype.map.call(arguments, String).join(' '));
    return original.apply(console, arguments);
  };
})();
