/* cmcfit report: draws the plots of the page from its JSON data with plotly.js (beside the page).
   Units: mm and degrees; geometry in the hand TCS. Hand cards are drawn when opened. */
(function () {
  'use strict';
  var R = window.cmcfitReport;
  var status = document.getElementById('cmcfit-status');
  if (typeof Plotly === 'undefined') {
    R.record('plotly.js did not load (expected plotly.min.js beside the page)');
    status.setAttribute('data-ready', 'error');
    return;
  }
  var D = JSON.parse(document.getElementById('cmcfit-data').textContent);
  var CONFIG = { displaylogo: false, responsive: true, displayModeBar: 'hover',
                 modeBarButtonsToRemove: ['lasso2d', 'select2d', 'sendDataToCloud'] };
  var FONT = { family: 'system-ui, -apple-system, "Segoe UI", Roboto, sans-serif', size: 12 };
  var ANGLE = { fe: ['θ1 FE', '#1f77b4'], ps: ['θ2 PS', '#9467bd'], aa: ['θ3 AA', '#d62728'] };
  var L = 35; // half length of a drawn axis, mm

  function color(m) { return D.colors[m] || '#444444'; }

  function seq(t0, dt, n) {
    var a = new Array(n);
    for (var i = 0; i < n; i++) { a[i] = Math.round((t0 + i * dt) * 1000) / 1000; }
    return a;
  }

  function joinReps(reps, f) { // concatenate per-repetition arrays with a gap (null) between
    var out = [];
    reps.forEach(function (r, i) {
      if (i > 0) { out.push(null); }
      Array.prototype.push.apply(out, f(r));
    });
    return out;
  }

  function merge(a, b) {
    var out = {};
    [a, b].forEach(function (o) { Object.keys(o || {}).forEach(function (k) { out[k] = o[k]; }); });
    return out;
  }

  function draw(div, traces, layout) {
    layout = merge({ font: FONT, margin: { l: 60, r: 20, t: 40, b: 50 },
                     paper_bgcolor: 'white', plot_bgcolor: 'white' }, layout);
    R.pending++;
    return Plotly.newPlot(div, traces, layout, CONFIG).then(function () {
      div.setAttribute('data-drawn', '1');
      R.drawn++;
    }, function (e) {
      R.record('plot ' + (div.id || div.getAttribute('data-plot')) + ': ' + (e && e.stack || e));
    }).then(function () { R.pending--; });
  }

  // ------------------------------------------------------------------------------- 3-D view

  function add(p, d, s) { return [p[0] + s * d[0], p[1] + s * d[1], p[2] + s * d[2]]; }

  function segment(p, d, name, opts) {
    var a = add(p, d, -L), b = add(p, d, L);
    return merge({ type: 'scatter3d', mode: 'lines', name: name,
                   x: [a[0], b[0]], y: [a[1], b[1]], z: [a[2], b[2]],
                   hovertemplate: name + '<extra></extra>' }, opts);
  }

  function perpendicular(d) {
    var h = Math.abs(d[0]) < 0.9 ? [1, 0, 0] : [0, 1, 0];
    var k = h[0] * d[0] + h[1] * d[1] + h[2] * d[2];
    var u = [h[0] - k * d[0], h[1] - k * d[1], h[2] - k * d[2]];
    var n = Math.hypot(u[0], u[1], u[2]);
    u = [u[0] / n, u[1] / n, u[2] / n];
    var v = [d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0]];
    return [u, v];
  }

  function cone(p, d, halfDeg, name, col, group) { // a double cone about the axis line
    var uv = perpendicular(d), u = uv[0], v = uv[1], n = 32;
    var r = L * Math.tan(halfDeg * Math.PI / 180);
    var x = [p[0]], y = [p[1]], z = [p[2]], I = [], J = [], K = [];
    [1, -1].forEach(function (s, side) {
      var c = add(p, d, s * L), base = 1 + side * n;
      for (var i = 0; i < n; i++) {
        var a = 2 * Math.PI * i / n, ca = Math.cos(a) * r, sa = Math.sin(a) * r;
        x.push(c[0] + ca * u[0] + sa * v[0]);
        y.push(c[1] + ca * u[1] + sa * v[1]);
        z.push(c[2] + ca * u[2] + sa * v[2]);
        I.push(0); J.push(base + i); K.push(base + (i + 1) % n);
      }
    });
    return { type: 'mesh3d', x: x, y: y, z: z, i: I, j: J, k: K, color: col, opacity: 0.12,
             name: name, legendgroup: group, showlegend: true, flatshading: true,
             hoverinfo: 'name' };
  }

  function markers(pts, labels, col, name, opts) {
    if (!pts) { return null; }
    var idx = [0, 1, 2, 0];
    return merge({ type: 'scatter3d', mode: 'lines+markers+text', name: name,
                   x: idx.map(function (i) { return pts[i][0]; }),
                   y: idx.map(function (i) { return pts[i][1]; }),
                   z: idx.map(function (i) { return pts[i][2]; }),
                   text: labels.concat(['']), textposition: 'top center',
                   marker: { size: 5, color: col }, line: { color: col, width: 3 },
                   hovertemplate: '%{text} (%{x:.1f}, %{y:.1f}, %{z:.1f}) mm<extra>' + name +
                     '</extra>' }, opts);
  }

  function handTraces(h, opts) { // one hand's markers, axes per approach, and T2 path
    var g = h.geometry, out = [];
    var grp = 'hand-' + h.key;
    var base = merge({ legendgroup: grp, showlegend: false }, opts);
    var hm = markers(g.hand_markers, ['H1', 'H2', 'H3'], '#555555', h.label + ' hand markers',
                     base);
    var tm = markers(g.thumb_markers, ['T1', 'T2', 'T3'], '#8c564b',
                     h.label + ' thumb markers (reference pose, ' + h.primary + ')', base);
    if (hm) { out.push(hm); }
    if (tm) { out.push(tm); }
    g.axes.forEach(function (a) {
      var c = color(a.method);
      out.push(segment(a.fe_point, a.fe_dir, h.label + ' FE (' + a.method + ')',
                       merge(base, { line: { color: c, width: 5 } })));
      out.push(segment(a.aa_point, a.aa_dir, h.label + ' AA (' + a.method + ')',
                       merge(base, { line: { color: c, width: 5, dash: 'longdash' } })));
      out.push(merge(base, { type: 'scatter3d', mode: 'lines+markers',
                             name: h.label + ' PS (common perpendicular, d = ' +
                               a.d_mm.toFixed(2) + ' mm, ' + a.method + ')',
                             x: [a.fe_point[0], a.aa_point[0]], y: [a.fe_point[1], a.aa_point[1]],
                             z: [a.fe_point[2], a.aa_point[2]],
                             line: { color: c, width: 3, dash: 'dot' },
                             marker: { size: 3, color: c } }));
    });
    if (h.reps.length) {
      out.push(merge(base, { type: 'scatter3d', mode: 'lines', name: h.label + ' T2 path',
                             x: joinReps(h.reps, function (r) { return r.t2[0]; }),
                             y: joinReps(h.reps, function (r) { return r.t2[1]; }),
                             z: joinReps(h.reps, function (r) { return r.t2[2]; }),
                             line: { color: '#8c564b', width: 1.5 }, opacity: 0.5,
                             hoverinfo: 'skip' }));
    }
    if (out.length && !(opts && opts.showlegend)) { // one legend entry for all of them
      out[0] = merge(out[0], { showlegend: true, name: h.label + ': its markers, axes (' +
                               h.methods.join(', ') + ') and T2 path' });
    }
    return out;
  }

  function view3d(div) {
    var co = D.cohort, traces = [];
    var who = D.kind === 'study' ? 'mean of the hands' : 'this hand';
    var hm = markers(co.hand_markers, ['H1', 'H2', 'H3'], '#333333',
                     'hand markers (' + who + ')');
    var tm = markers(co.thumb_markers, ['T1', 'T2', 'T3'], '#8c564b',
                     'thumb markers, reference pose (' + who + ')');
    if (hm) { traces.push(hm); }
    if (tm) { traces.push(tm); }
    var primary = D.primary || D.methods[0]; // cmcfit.report.data.primary_method
    var cones = [];
    D.methods.forEach(function (method) {
      var ms = co.means.filter(function (m) { return m.method === method; });
      var c = color(method), grp = 'mean-' + method, first = true;
      var halves = ms.map(function (m) { return m.axis + ' ' + m.half_angle_deg.toFixed(1) + '°'; });
      ms.forEach(function (m) {
        var what = D.kind === 'study' ? method + ': mean axes (n = ' + m.n + ')'
                                      : method + ': FE (solid) and AA (dashed) axes';
        traces.push(segment(m.point, m.dir, what, {
          legendgroup: grp, showlegend: first, hovertemplate: 'mean ' + m.axis + ', ' + method +
            '<extra></extra>',
          line: { color: c, width: 8, dash: m.axis === 'AA' ? 'longdash' : 'solid' } }));
        first = false;
      });
      var shown = true;
      ms.forEach(function (m) {
        if (m.half_angle_deg > 0.05) {
          var t = cone(m.point, m.dir, m.half_angle_deg, method + ': ' +
                       (m.cone || 'deviation cones') + ' (' +
                       halves.join(', ') + ')', c, 'cone-' + method);
          t.showlegend = shown;
          t.hovertemplate = m.axis + ' cone, ' + method + ': ' + m.half_angle_deg.toFixed(1) +
            '°<extra></extra>';
          t.hoverinfo = undefined;
          if (method !== primary) { t.visible = 'legendonly'; }
          cones.push(t);
          shown = false;
        }
      });
    });
    Array.prototype.push.apply(traces, cones);
    if (D.kind === 'study') { // every hand's axes per approach, off until the legend says
      D.methods.forEach(function (method) {
        var xs = [], ys = [], zs = [];
        D.hands.forEach(function (h) {
          h.geometry.axes.forEach(function (a) {
            if (a.method !== method) { return; }
            [[a.fe_point, a.fe_dir], [a.aa_point, a.aa_dir]].forEach(function (pd) {
              var p = add(pd[0], pd[1], -L), q = add(pd[0], pd[1], L);
              xs.push(p[0], q[0], null); ys.push(p[1], q[1], null); zs.push(p[2], q[2], null);
            });
          });
        });
        traces.push({ type: 'scatter3d', mode: 'lines', name: 'every hand, ' + method,
                      x: xs, y: ys, z: zs, visible: 'legendonly', legendgroup: 'all-' + method,
                      line: { color: color(method), width: 2 }, opacity: 0.6,
                      hoverinfo: 'name' });
      });
    } else {
      handTraces(D.hands[0], { showlegend: true }).forEach(function (t) {
        if (t.name.indexOf('T2 path') >= 0 || t.name.indexOf(' PS ') >= 0) { traces.push(t); }
      });
    }
    var axis = function (t) {
      return { title: { text: t }, backgroundcolor: '#fbfbfc', gridcolor: '#e3e6ea',
               zerolinecolor: '#b8bec5' };
    };
    var n0 = traces.length;
    var p = draw(div, traces, {
      height: 680, margin: { l: 0, r: 0, t: 30, b: 0 },
      title: { text: D.kind === 'study' ? 'Mean FE (solid) and AA (dashed) axes of each ' +
                                          'approach, hand TCS'
                                        : 'FE (solid) and AA (dashed) axes, hand TCS',
               x: 0.02, xanchor: 'left' },
      legend: { x: 0.70, xanchor: 'left', y: 0.95, bgcolor: 'rgba(255,255,255,0.85)',
                font: { size: 11 } },
      scene: { domain: { x: [0, 0.70], y: [0, 1] }, aspectmode: 'data',
               xaxis: axis('x distal (mm)'), yaxis: axis('y radial (mm)'),
               zaxis: axis('z dorsal (mm)'),
               camera: { eye: { x: -0.9, y: 1.5, z: 1.1 }, up: { x: 0, y: 0, z: 1 } } }
    });
    var select = document.getElementById('hand-select');
    if (select) {
      select.addEventListener('change', function () {
        var extra = div.data.length - n0, chain = Promise.resolve();
        if (extra > 0) {
          var idx = [];
          for (var i = n0; i < div.data.length; i++) { idx.push(i); }
          chain = Plotly.deleteTraces(div, idx);
        }
        if (select.value !== '') {
          var h = D.hands[+select.value];
          chain = chain.then(function () { return Plotly.addTraces(div, handTraces(h, {})); });
        }
        chain.catch(function (e) { R.record('hand select: ' + e); });
      });
    }
    return p;
  }

  // ---------------------------------------------------------------------------- distributions

  function quantity(list, key) {
    for (var i = 0; i < list.length; i++) { if (list[i][0] === key) { return list[i]; } }
    return null;
  }

  function boxes(div, block, key, withTruth) {
    var q = quantity(block.quantities, key), traces = [];
    var names = D.methods.slice();
    if (withTruth && block.series.truth) { names.push('truth'); }
    names.forEach(function (m) {
      var vals = (block.series[m] || {})[key] || [];
      if (!vals.some(function (v) { return v !== null; })) { return; }
      var labels = (D.distributions.labels || {})[m] || [];
      traces.push({ type: 'box', name: m, y: vals, text: labels, boxpoints: 'all', jitter: 0.5,
                    pointpos: 0, marker: { color: color(m), size: 5, opacity: 0.8 },
                    line: { color: color(m), width: 1.5 }, fillcolor: 'rgba(0,0,0,0)',
                    hovertemplate: '%{text}: %{y:.2f} ' + q[2] + '<extra>' + m + '</extra>' });
    });
    var shapes = [], notes = [];
    if (q.length > 3 && q[3] !== null) {
      shapes.push({ type: 'line', xref: 'paper', x0: 0, x1: 1, yref: 'y', y0: q[3], y1: q[3],
                    line: { color: '#222', width: 1, dash: 'dash' } });
      notes.push({ xref: 'paper', x: 0, xanchor: 'left', yref: 'y', y: q[3], yanchor: 'bottom',
                   text: 'paper ' + q[3] + ' ' + q[2], showarrow: false,
                   font: { size: 10, color: '#222' } });
    }
    return draw(div, traces, { height: 340, title: { text: q[1], font: { size: 13 }, x: 0.02,
                                                     xanchor: 'left' },
                               showlegend: false, shapes: shapes, annotations: notes,
                               yaxis: { title: { text: q[1] + ' (' + q[2] + ')' },
                                        zeroline: false, gridcolor: '#eceff2' } });
  }

  // -------------------------------------------------------------------------------- hand card

  function anglesPlot(div, h) {
    var traces = [], shapes = [];
    var axes = { fe: 'y', ps: 'y2', aa: 'y3' };
    ['fe', 'ps', 'aa'].forEach(function (a) {
      h.reps.forEach(function (r, i) {
        traces.push({ type: 'scatter', mode: 'lines', x: seq(r.t0, r.dt, r[a].length), y: r[a],
                      name: ANGLE[a][0], legendgroup: a, showlegend: i === 0, yaxis: axes[a],
                      line: { color: ANGLE[a][1], width: 1.3 },
                      hovertemplate: ANGLE[a][0] + ' %{y:.1f}° at %{x:.2f} s<extra>' + r.name +
                        '</extra>' });
      });
    });
    h.reps.forEach(function (r, i) {
      r.clip.forEach(function (c) {
        shapes.push({ type: 'rect', xref: 'x', yref: 'paper', x0: c[0], x1: c[1], y0: 0, y1: 1,
                      fillcolor: '#e9ecef', opacity: 0.7, line: { width: 0 }, layer: 'below' });
      });
      shapes.push({ type: 'line', xref: 'x', yref: 'paper', x0: r.t0, x1: r.t0, y0: 0, y1: 1,
                    line: { color: '#888', width: 1, dash: i ? 'dot' : 'solid' } });
    });
    var ann = h.reps.map(function (r, i) {
      return { xref: 'x', yref: 'paper', x: r.t0, y: 1.0, xanchor: 'left', yanchor: 'bottom',
               text: 'rep ' + (i + 1) + ': ' + r.name, showarrow: false, font: { size: 10 } };
    });
    return draw(div, traces, {
      height: 520, title: { text: 'Joint angles over time (' + h.primary +
                                  '; grey: static ends left out of the fit)', font: { size: 13 } },
      margin: { l: 60, r: 20, t: 50, b: 50 }, shapes: shapes, annotations: ann,
      legend: { orientation: 'h', x: 1, xanchor: 'right', y: 1.08 },
      xaxis: { anchor: 'y3', title: { text: 'time (s): repetition 1, then 2' } },
      yaxis: { domain: [0.70, 1.0], title: { text: 'θ1 FE (deg)' } },
      yaxis2: { domain: [0.36, 0.64], title: { text: 'θ2 PS (deg)' } },
      yaxis3: { domain: [0.0, 0.30], title: { text: 'θ3 AA (deg)' } }
    });
  }

  function psByPlot(div, h) {
    var traces = h.methods.map(function (m) {
      return { type: 'scatter', mode: 'lines', name: m,
               x: joinReps(h.reps, function (r) { return seq(r.t0, r.dt_ps, r.ps_by[m].length); }),
               y: joinReps(h.reps, function (r) { return r.ps_by[m]; }),
               line: { color: color(m), width: 1.2 },
               hovertemplate: 'θ2 %{y:.1f}°<extra>' + m + '</extra>' };
    });
    return draw(div, traces, { height: 360, title: { text: 'PS angle θ2 under each approach',
                                                     font: { size: 13 } },
                               legend: { orientation: 'h', y: -0.25 },
                               xaxis: { title: { text: 'time (s)' } },
                               yaxis: { title: { text: 'θ2 PS (deg)' } } });
  }

  function envelopePlot(div, h) {
    var fe = joinReps(h.reps, function (r) { return r.fe; });
    var aa = joinReps(h.reps, function (r) { return r.aa; });
    var ps = joinReps(h.reps, function (r) { return r.ps; });
    var traces = [{ type: 'scatter', mode: 'markers', x: fe, y: aa, name: 'samples',
                    marker: { size: 4, color: ps, colorscale: 'Viridis', showscale: true,
                              colorbar: { title: { text: 'θ2 PS (deg)' }, thickness: 12 } },
                    hovertemplate: 'θ1 %{x:.1f}°, θ3 %{y:.1f}°, θ2 %{marker.color:.1f}°' +
                      '<extra></extra>' }];
    if (h.envelope[0].length) {
      traces.push({ type: 'scatter', mode: 'lines', x: h.envelope[0], y: h.envelope[1],
                    name: 'convex hull', line: { color: '#222', width: 1.5 },
                    hoverinfo: 'skip' });
    }
    return draw(div, traces, { height: 380, showlegend: false,
                               title: { text: 'Range of motion: θ1–θ3 plane, colour θ2 (' +
                                              h.primary + ')', font: { size: 13 } },
                               xaxis: { title: { text: 'θ1 FE (deg)' }, zeroline: true },
                               yaxis: { title: { text: 'θ3 AA (deg)' }, zeroline: true,
                                        scaleanchor: 'x' } });
  }

  function pathPlot(div, h, view) {
    var j = view === 'radial' ? 2 : 1;
    var reps = ['#1f77b4', '#ff7f0e'];
    var traces = h.reps.map(function (r, i) {
      return { type: 'scatter', mode: 'lines', x: r.t2[0], y: r.t2[j], name: 'T2, rep ' + (i + 1),
               line: { color: reps[i % 2], width: 1 }, opacity: 0.85,
               hovertemplate: '(%{x:.1f}, %{y:.1f}) mm<extra>rep ' + (i + 1) + '</extra>' };
    });
    var g = h.geometry.hand_markers;
    if (g) {
      traces.push({ type: 'scatter', mode: 'markers+text', x: g.map(function (p) { return p[0]; }),
                    y: g.map(function (p) { return p[j]; }), text: ['H1', 'H2', 'H3'],
                    textposition: 'top center', name: 'hand markers',
                    marker: { color: '#333', size: 7, symbol: 'square' } });
    }
    var title = view === 'radial' ? 'T2 path, radial view (x–z)' : 'T2 path, palmar view (x–y)';
    return draw(div, traces, { height: 380, title: { text: title, font: { size: 13 } },
                               legend: { orientation: 'h', y: -0.25 },
                               xaxis: { title: { text: 'x distal (mm)' } },
                               yaxis: { title: { text: view === 'radial' ? 'z dorsal (mm)'
                                                                          : 'y radial (mm)' },
                                        scaleanchor: 'x' } });
  }

  function restartsPlot(div, h) {
    var methods = h.methods.filter(function (m) {
      return (h.restarts[m] || []).some(function (c) { return c.length; });
    });
    var n = methods.length, gap = 0.06, traces = [], layout = { annotations: [] };
    var reps = ['#1f77b4', '#ff7f0e'];
    methods.forEach(function (m, k) {
      var sx = k ? String(k + 1) : '';
      var x0 = k / n + (k ? gap / 2 : 0), x1 = (k + 1) / n - (k < n - 1 ? gap / 2 : 0);
      h.restarts[m].forEach(function (costs, i) {
        var sorted = costs.slice().sort(function (a, b) { return a - b; });
        traces.push({ type: 'scatter', mode: 'markers+lines', name: 'rep ' + (i + 1),
                      legendgroup: 'rep' + i, showlegend: k === 0,
                      x: sorted.map(function (_, q) { return q + 1; }), y: sorted,
                      xaxis: 'x' + sx, yaxis: 'y' + sx,
                      marker: { color: reps[i % 2], size: 6 }, line: { color: reps[i % 2],
                                                                       width: 1 },
                      hovertemplate: 'restart %{x}: cost %{y:.5g}<extra>' + m + ', rep ' +
                        (i + 1) + '</extra>' });
      });
      layout['xaxis' + sx] = { domain: [x0, x1], anchor: 'y' + sx, dtick: 1,
                               title: { text: 'restart (by cost)' } };
      layout['yaxis' + sx] = { anchor: 'x' + sx, title: { text: k ? '' : 'cost' } };
      layout.annotations.push({ xref: 'paper', yref: 'paper', x: (x0 + x1) / 2, y: 1.02,
                                xanchor: 'center', yanchor: 'bottom', showarrow: false,
                                text: m, font: { size: 12 } });
    });
    layout.height = 300;
    layout.legend = { orientation: 'h', x: 0, xanchor: 'left', y: 1.22 };
    layout.margin = { l: 60, r: 20, t: 60, b: 50 };
    return draw(div, traces, layout);
  }

  var drawnHands = {};

  function renderHand(i) {
    if (drawnHands[i]) { return drawnHands[i]; }
    var h = D.hands[i], card = document.querySelector('details.card[data-hand="' + i + '"]');
    var jobs = [];
    card.querySelectorAll('.plot').forEach(function (div) {
      var kind = div.getAttribute('data-plot');
      if (kind === 'angles') { jobs.push(anglesPlot(div, h)); }
      else if (kind === 'psby') { jobs.push(psByPlot(div, h)); }
      else if (kind === 'envelope') { jobs.push(envelopePlot(div, h)); }
      else if (kind === 'radial' || kind === 'palmar') { jobs.push(pathPlot(div, h, kind)); }
      else if (kind === 'restarts') { jobs.push(restartsPlot(div, h)); }
    });
    drawnHands[i] = Promise.all(jobs);
    return drawnHands[i];
  }

  // --------------------------------------------------------------------------------- tables

  function sortKey(cell) {
    var v = cell.getAttribute('data-v');
    if (v !== null) { return [0, parseFloat(v)]; }
    var t = cell.textContent;
    return t === '–' ? [2, 0] : [1, t];
  }

  document.querySelectorAll('table.sortable').forEach(function (table) {
    var heads = table.querySelectorAll('thead th');
    heads.forEach(function (th, j) {
      th.title = 'sort';
      th.addEventListener('click', function () {
        var asc = th.getAttribute('data-sort') !== 'asc';
        heads.forEach(function (o) { o.removeAttribute('data-sort'); });
        th.setAttribute('data-sort', asc ? 'asc' : 'desc');
        var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (a, b) {
          var x = sortKey(a.cells[j]), y = sortKey(b.cells[j]);
          if (x[0] !== y[0]) { return x[0] - y[0]; }
          var c = x[1] < y[1] ? -1 : x[1] > y[1] ? 1 : 0;
          return asc ? c : -c;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });

  // ---------------------------------------------------------------------------------- start

  var jobs = [];
  document.querySelectorAll('.plot[data-plot]').forEach(function (div) {
    var kind = div.getAttribute('data-plot');
    if (kind === 'view3d') { jobs.push(view3d(div)); }
    else if (kind === 'dist') { jobs.push(boxes(div, D.distributions, div.getAttribute('data-key'),
                                                true)); }
    else if (kind === 'repeat') { jobs.push(boxes(div, D.repeatability,
                                                  div.getAttribute('data-key'), false)); }
  });
  document.querySelectorAll('details.card').forEach(function (card) {
    var i = +card.getAttribute('data-hand');
    if (card.open) { jobs.push(renderHand(i)); }
    card.addEventListener('toggle', function () { if (card.open) { renderHand(i); } });
  });
  R.renderAll = function () {
    var all = [];
    document.querySelectorAll('details.card').forEach(function (card) {
      card.open = true;
      all.push(renderHand(+card.getAttribute('data-hand')));
    });
    return Promise.all(all);
  };
  var button = document.getElementById('open-all');
  if (button) { button.addEventListener('click', function () { R.renderAll(); }); }
  Promise.all(jobs).then(function () {
    R.ready = true;
    status.setAttribute('data-ready', '1');
  });
})();
