"""Deterministic 256x256 8-bit texture for case K ("seeded multi-octave value noise"), pure Python.

Exact algorithm (only IEEE-754 double + - * / and integer arithmetic; no libm call, so any language
reproduces it bit-exactly):
  * LCG: state_0 = 20240607; state_{n+1} = (1103515245*state_n + 12345) mod 2^31; each draw returns
    r = state_{n+1} / 2^31 (a double in [0,1)).
  * Octaves, in this order: (n, a) = (4, 1.0), (16, 1.0), (64, 1.0), (128, 0.7).
    For each octave draw a (n+1)x(n+1) grid g[gi][gj] row by row (gi outer, gj inner, n+1 values per row).
    Cell size c = 256/n. For each pixel (i = row, j = column, 0..255):
      yi = i/c, i0 = int(yi), ti = yi - i0, ti = ti*ti*(3 - 2*ti)     (smoothstep)
      yj = j/c, j0 = int(yj), tj = yj - j0, tj = tj*tj*(3 - 2*tj)
      val = (g[i0][j0]*(1-tj) + g[i0][j0+1]*tj)*(1-ti) + (g[i0+1][j0]*(1-tj) + g[i0+1][j0+1]*tj)*ti
      f[i][j] += a*val       (f starts at 0.0; octaves accumulated in the order above)
  * mn = min f, mx = max f;  T[i][j] = floor(10 + 235*(f[i][j] - mn)/(mx - mn) + 0.5)  -> grey levels 10..245.
Written as binary PGM (P5, 256 256, maxval 255, header b'P5\\n256 256\\n255\\n') to texture.pgm.
"""
import math

W = H = 256
OCT = [(4, 1.0), (16, 1.0), (64, 1.0), (128, 0.7)]
state = 20240607


def rnd():
    global state
    state = (1103515245 * state + 12345) % 2147483648
    return state / 2147483648.0


f = [[0.0] * W for _ in range(H)]
for (n, a) in OCT:
    g = [[rnd() for _ in range(n + 1)] for _ in range(n + 1)]
    c = W / n
    for i in range(H):
        gi = i / c; i0 = int(gi); ti = gi - i0; ti = ti * ti * (3 - 2 * ti)
        for j in range(W):
            gj = j / c; j0 = int(gj); tj = gj - j0; tj = tj * tj * (3 - 2 * tj)
            v = (g[i0][j0] * (1 - tj) + g[i0][j0 + 1] * tj) * (1 - ti) + (g[i0 + 1][j0] * (1 - tj) + g[i0 + 1][j0 + 1] * tj) * ti
            f[i][j] += a * v
mn = min(min(r) for r in f); mx = max(max(r) for r in f)
pix = bytearray(); margin = 1.0
for i in range(H):
    for j in range(W):
        v = 10 + 235 * (f[i][j] - mn) / (mx - mn)
        margin = min(margin, abs(v + 0.5 - round(v + 0.5)))
        pix.append(int(math.floor(v + 0.5)))
with open('texture.pgm', 'wb') as fh:
    fh.write(b'P5\n256 256\n255\n' + bytes(pix))
print('texture.pgm written; min/max grey', min(pix), max(pix), 'mean', sum(pix) / len(pix),
      '; rounding safety margin', margin)
