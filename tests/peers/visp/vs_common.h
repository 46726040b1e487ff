// Shared helpers for the ViSP 3.5 peer-reference programs (our own code).
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpThetaUVector.h>
#include <visp3/core/vpTranslationVector.h>
#include <visp3/core/vpColVector.h>
#include <visp3/core/vpMatrix.h>

// ---------- minimal JSON writer (numbers printed with %.17g) ----------
struct Json {
  std::ostringstream os;
  static std::string num(double x) {
    if (!std::isfinite(x)) return "null";
    char b[64]; snprintf(b, sizeof b, "%.17g", x); return b;
  }
  static std::string vec(const std::vector<double> &v) {
    std::string s = "[";
    for (size_t i = 0; i < v.size(); i++) { if (i) s += ", "; s += num(v[i]); }
    return s + "]";
  }
  static std::string vec(const vpColVector &v) {
    std::vector<double> w(v.size()); for (unsigned i = 0; i < v.size(); i++) w[i] = v[i]; return vec(w);
  }
  static std::string ivec(const std::vector<int> &v) {
    std::string s = "[";
    for (size_t i = 0; i < v.size(); i++) { if (i) s += ", "; s += std::to_string(v[i]); }
    return s + "]";
  }
  static std::string str(const std::string &x) { return "\"" + x + "\""; }
  static std::string mat(const vpMatrix &M) {
    std::string s = "[";
    for (unsigned i = 0; i < M.getRows(); i++) {
      if (i) s += ", ";
      std::vector<double> r(M.getCols()); for (unsigned j = 0; j < M.getCols(); j++) r[j] = M[i][j];
      s += vec(r);
    }
    return s + "]";
  }
};

// Pose as JSON: translation + theta-u (ViSP convention) + full 4x4 matrix.
inline std::string poseJson(const vpHomogeneousMatrix &M) {
  vpTranslationVector t = M.getTranslationVector();
  vpThetaUVector tu = M.getThetaUVector();
  std::vector<double> tv = {t[0], t[1], t[2]}, tuv = {tu[0], tu[1], tu[2]};
  vpMatrix H(4, 4); for (unsigned i = 0; i < 4; i++) for (unsigned j = 0; j < 4; j++) H[i][j] = M[i][j];
  double ang = std::sqrt(tu[0]*tu[0] + tu[1]*tu[1] + tu[2]*tu[2]);
  return "{\"t\": " + Json::vec(tv) + ", \"thetau\": " + Json::vec(tuv) +
         ", \"theta_deg\": " + Json::num(ang * 180.0 / M_PI) + ", \"M\": " + Json::mat(H) + "}";
}

// Capture std::cout (vpRobot::saturateVelocities(..., verbose=true) prints
// "Excess velocity ..." there) so that stdout stays pure JSON.
struct CoutCapture {
  std::stringstream buf; std::streambuf *old;
  CoutCapture() { old = std::cout.rdbuf(buf.rdbuf()); }
  ~CoutCapture() { std::cout.rdbuf(old); }
  std::string take() { std::string s = buf.str(); buf.str(""); buf.clear(); return s; }
};

inline int firstBelow(const std::vector<double> &e, double thr) {
  for (size_t k = 0; k < e.size(); k++) if (e[k] < thr) return (int)k;
  return -1;
}

// Smallest singular value of a matrix (copy: vpMatrix::svd overwrites its argument with U).
inline std::vector<double> singularValues(const vpMatrix &L) {
  vpMatrix U = L; vpColVector w; vpMatrix V;
  U.svd(w, V);
  std::vector<double> s(w.size()); for (unsigned i = 0; i < w.size(); i++) s[i] = w[i];
  std::sort(s.begin(), s.end());
  return s; // ascending
}
