#!/usr/bin/python3
"""The plots of docs/scale.md, drawn with OpenCV (no matplotlib on these machines).

  plot_scale.py --curve CURVE.txt --ga GA.txt [--upstream UP.jsonl] --frames FRAMES.csv \
      --cost docs/images/scale_cost.png --frame-plot docs/images/scale_frames.png

--ga2 GA2.txt adds a second alignment series. CURVE.txt / GA.txt: the output of `test3r bench-scene --curve ...` / `--ga ...` (their table rows
are parsed); UP.jsonl: lines {"n", "edges", "init_seconds", "iterations_per_second", "peak_mb"}
of upstream's complete graph; FRAMES.csv: `--curve-csv` (views, graph, frame, rotation_deg,
centre_error). Also prints the least-squares exponents of time and memory against N (log-log).
"""
import argparse
import csv
import json
import math

import cv2
import numpy as np

ap = argparse.ArgumentParser()
ap.add_argument('--curve', required=True)
ap.add_argument('--ga', required=True)
ap.add_argument('--ga2', help='a second --ga table (e.g. swin-5-noncyclic rows)')
ap.add_argument('--ga2-label', default='swin-5-noncyclic')
ap.add_argument('--upstream')
ap.add_argument('--frames', required=True, nargs='+')
ap.add_argument('--frame-views', type=int, nargs='*', default=[16, 64, 128, 256])
ap.add_argument('--cost', required=True)
ap.add_argument('--frame-plot', required=True)
ap.add_argument('--niter', type=int, default=300, help='iterations a full alignment runs')
args = ap.parse_args()


def curve_rows(path):
    rows = []
    for line in open(path):
        f = line.split()
        # n graph pairs triplets infer ttt align peak store rot_med / rot_max centre_med / max
        if len(f) >= 14 and f[0].isdigit() and f[10] == '/':
            rows.append(dict(n=int(f[0]), graph=f[1], pairs=int(f[2]), infer=float(f[4]),
                             ttt=float(f[5]), align=float(f[6]), peak=float(f[7])))
    return rows


def ga_rows(path):
    rows = []
    for line in open(path):
        f = line.split()
        # n graph [= resolved] edges init it/s peak start store
        if len(f) >= 8 and f[0].isdigit():
            k = 3 if len(f) > 2 and f[2] == '=' else 1
            edges, init, its, peak = int(f[k + 1]), float(f[k + 2]), float(f[k + 3]), float(f[k + 4])
            rows.append(dict(n=int(f[0]), edges=edges, seconds=init + args.niter / its, peak=peak))
    return rows


def fit(xs, ys):
    lx, ly = np.log(np.array(xs, float)), np.log(np.array(ys, float))
    return float(np.polyfit(lx, ly, 1)[0])


W, H, M = 620, 420, 70  # one panel and its margin
WHITE, BLACK, GREY = (255, 255, 255), (0, 0, 0), (200, 200, 200)
COLOURS = [(200, 80, 0), (0, 140, 0), (0, 0, 200), (150, 0, 150), (0, 150, 220), (90, 90, 90)]


def panel(title, xlabel, ylabel, series, logx=True, logy=True):
    """series: (label, xs, ys, colour, dashed). Returns a BGR image."""
    img = np.full((H, W, 3), 255, np.uint8)
    xs = [x for s in series for x in s[1]]
    ys = [y for s in series for y in s[2] if y > 0]
    tx = (lambda v: math.log10(v)) if logx else (lambda v: v)
    ty = (lambda v: math.log10(v)) if logy else (lambda v: v)
    x0, x1 = tx(min(xs)), tx(max(xs))
    y0, y1 = ty(min(ys)), ty(max(ys))
    if logy:
        y0, y1 = math.floor(y0), math.ceil(y1)
    else:
        y0, y1 = 0, math.ceil(y1 * 1.05 / 25) * 25
    if logx:
        x0, x1 = x0 - 0.05, x1 + 0.05
    else:
        x0, x1 = x0 - 1, x1 + 1
    px = lambda v: int(M + (tx(v) - x0) / (x1 - x0) * (W - M - 20))
    py = lambda v: int(H - M + 20 - (ty(v) - y0) / (y1 - y0) * (H - M - 20 - 30))
    left, right, top, bottom = M, W - 20, 30, H - M + 20
    cv2.rectangle(img, (left, top), (right, bottom), BLACK, 1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    # y grid: decades (log) or 5 steps
    if logy:
        ticks = [10 ** k for k in range(int(y0), int(y1) + 1)]
    else:
        step = (y1 - y0) / 5
        ticks = [y0 + k * step for k in range(6)]
    for t in ticks:
        y = py(t) if logy else int(bottom - (t - y0) / (y1 - y0) * (bottom - top))
        if top <= y <= bottom:
            cv2.line(img, (left, y), (right, y), GREY, 1)
            label = ('%g' % t) if logy else ('%.0f' % t if step >= 1 else '%.2f' % t)
            cv2.putText(img, label, (5, y + 4), font, 0.4, BLACK, 1, cv2.LINE_AA)
    xt = sorted(set(xs)) if logx else [0, 25, 50, 75, 100]
    for t in xt:
        x = px(t)
        cv2.line(img, (x, bottom), (x, bottom + 4), BLACK, 1)
        cv2.putText(img, str(t), (x - 8, bottom + 18), font, 0.4, BLACK, 1, cv2.LINE_AA)
    cv2.putText(img, title, (left, 20), font, 0.5, BLACK, 1, cv2.LINE_AA)
    cv2.putText(img, xlabel, (W // 2 - 40, H - 12), font, 0.45, BLACK, 1, cv2.LINE_AA)
    cv2.putText(img, ylabel, (left + 5, top + 15), font, 0.4, BLACK, 1, cv2.LINE_AA)
    ly = top + 35  # legend rows
    for label, sx, sy, colour, dashed in series:
        yy = lambda v: py(v) if logy else int(bottom - (v - y0) / (y1 - y0) * (bottom - top))
        pts = [(px(x), yy(y)) for x, y in zip(sx, sy) if y > 0]
        for a, b in zip(pts, pts[1:]):
            if dashed:
                n = max(1, int(math.hypot(b[0] - a[0], b[1] - a[1]) / 8))
                for k in range(0, n, 2):
                    p = (int(a[0] + (b[0] - a[0]) * k / n), int(a[1] + (b[1] - a[1]) * k / n))
                    q = (int(a[0] + (b[0] - a[0]) * (k + 1) / n),
                         int(a[1] + (b[1] - a[1]) * (k + 1) / n))
                    cv2.line(img, p, q, colour, 2, cv2.LINE_AA)
            else:
                cv2.line(img, a, b, colour, 2 if len(pts) <= 20 else 1, cv2.LINE_AA)
        for p in pts if len(pts) <= 20 else []:
            cv2.circle(img, p, 4, colour, -1, cv2.LINE_AA)
    # the legend last, over the lines
    lx = right - 320 if logx else left  # log plots: bottom right, where the curves are not
    ly = bottom - 16 * len(series) + 8 if logx else ly
    for label, _, _, colour, _ in series:
        cv2.rectangle(img, (lx + 5, ly - 12), (lx + 315, ly + 4), WHITE, -1)
        cv2.line(img, (lx + 10, ly - 4), (lx + 35, ly - 4), colour, 2)
        cv2.putText(img, label, (lx + 40, ly), font, 0.4, colour, 1, cv2.LINE_AA)
        ly += 16
    return img


curve = curve_rows(args.curve)
sparse = sorted({r['n']: r for r in curve if r['n'] != 16 or r['graph'] == 'complete'}.values(),
                key=lambda r: r['n'])
ga = sorted(ga_rows(args.ga), key=lambda r: r['n'])
up = [json.loads(l) for l in open(args.upstream)] if args.upstream else []

ns = [r['n'] for r in sparse]
total = [r['infer'] + r['ttt'] + r['align'] for r in sparse]
big = [r for r in sparse if r['n'] >= 32]
if len(big) >= 2:
    print('native size, n >= 32 (sparse): time exponent %.2f, peak memory exponent %.2f, '
          'alignment time exponent %.2f' % (
              fit([r['n'] for r in big], [r['infer'] + r['ttt'] + r['align'] for r in big]),
              fit([r['n'] for r in big], [r['peak'] for r in big]),
              fit([r['n'] for r in big], [r['align'] for r in big])))
gbig = [r for r in ga if r['n'] >= 32]
if len(gbig) >= 2:
    print('512x384 alignment, n >= 32 (sparse): time exponent %.2f, peak memory exponent %.2f' % (
        fit([r['n'] for r in gbig], [r['seconds'] for r in gbig]),
        fit([r['n'] for r in gbig], [r['peak'] for r in gbig])))

t_series = [('reconstruct, native size (s)', ns, total, COLOURS[0], False),
            ('alignment 512x384, auto, %d it (s)' % args.niter, [r['n'] for r in ga],
             [r['seconds'] for r in ga], COLOURS[1], False)]
m_series = [('reconstruct, native size (MB)', ns, [r['peak'] for r in sparse], COLOURS[0], False),
            ('alignment 512x384, auto (MB)', [r['n'] for r in ga], [r['peak'] for r in ga], COLOURS[1],
             False)]
if args.ga2:
    ga2 = sorted(ga_rows(args.ga2), key=lambda r: r['n'])
    t_series.append(('alignment 512x384, %s (s)' % args.ga2_label, [r['n'] for r in ga2],
                     [r['seconds'] for r in ga2], COLOURS[3], False))
    m_series.append(('alignment 512x384, %s (MB)' % args.ga2_label, [r['n'] for r in ga2],
                     [r['peak'] for r in ga2], COLOURS[3], False))
if up:
    t_series.append(('upstream complete 512x384 (s)', [u['n'] for u in up],
                     [u['init_seconds'] + args.niter / u['iterations_per_second'] for u in up],
                     COLOURS[2], True))
    m_series.append(('upstream complete 512x384 (MB)', [u['n'] for u in up],
                     [u['peak_mb'] for u in up], COLOURS[2], True))
left = panel('time against views (log-log)', 'views N', 'seconds', t_series)
right = panel('peak resident memory against views (log-log)', 'views N', 'MB', m_series)
cv2.imwrite(args.cost, np.hstack([left, right]))

frames = {}
for row in (r for path in args.frames for r in csv.DictReader(open(path))):
    if int(row['views']) not in args.frame_views:
        continue
    key = (int(row['views']), row['graph'])
    frames.setdefault(key, []).append((int(row['frame']), float(row['rotation_deg'])))
series = []
for k, (key, values) in enumerate(sorted(frames.items())):
    values.sort()
    n = key[0]
    # frame position along the sequence in [0, 1] so that every N shares the axis
    series.append(('N = %d, %s' % key, [100.0 * f / max(1, n - 1) for f, _ in values],
                   [v for _, v in values], COLOURS[k % len(COLOURS)], False))
img = panel('per-view rotation error after the best global rotation', 'position in the sequence (%)',
            'degrees', series, logx=False, logy=False)
cv2.imwrite(args.frame_plot, img)
