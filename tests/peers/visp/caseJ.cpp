// Case J: joint-limit avoidance with vpServo::secondaryTaskJointLimitAvoidance (ViSP 3.5.0).
// Our own program. A redundant 7-joint "robot" whose end-effector Jacobian eJe is a FIXED 6x7 matrix J,
// cVe = identity, task type EYEINHAND_L_cVe_eJe, 4-point IBVS primary task (CURRENT, lambda 0.5).
// Kinematics: q_{k+1} = q_k + qdot_k*dt ; camera twist v_c = cVe*eJe*qdot = J*qdot (camera frame),
// wMc_{k+1} = wMc_k * expSE3(v_c*dt) via vpSimulatorCamera (velocity saturation disabled).
//
// usage: ./caseJ            -> full JSON (runs + probes) on stdout
//        ./caseJ explore    -> primary-task-only run with generous limits, prints joint ranges
#include <visp3/robot/vpSimulatorCamera.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/vs/vpServo.h>
#include <visp3/core/vpVelocityTwistMatrix.h>
#include "vs_common.h"

// Limits chosen after the exploration run (primary task alone: joint 5 goes 0 -> 0.2540, see RESULTS.md)
#ifndef LIMITED_JOINT
#define LIMITED_JOINT 5
#endif
#ifndef LIM_MIN
#define LIM_MIN (-0.15)
#endif
#ifndef LIM_MAX
#define LIM_MAX 0.15
#endif
#ifndef PROBE_K_LATE
#define PROBE_K_LATE 100
#endif
static const double DT = 0.04;
static const int NJ = 7;

static vpMatrix makeJ()
{
  // J = [ I_6 | a ], a = (0.5, -0.5, 0.5, 0.5, -0.5, 0.5)^T  plus two off-diagonal couplings
  // (J[0][4] = 0.2 and J[1][3] = -0.2) so that the map is not trivially separable.
  const double Jd[6][7] = {{1, 0, 0, 0, 0.2, 0, 0.5},
                           {0, 1, 0, -0.2, 0, 0, -0.5},
                           {0, 0, 1, 0, 0, 0, 0.5},
                           {0, 0, 0, 1, 0, 0, 0.5},
                           {0, 0, 0, 0, 1, 0, -0.5},
                           {0, 0, 0, 0, 0, 1, 0.5}};
  vpMatrix J(6, 7);
  for (int i = 0; i < 6; i++) for (int j = 0; j < 7; j++) J[i][j] = Jd[i][j];
  return J;
}

struct Setup {
  vpHomogeneousMatrix cdMo, cMo0;
  vpPoint point[4];
  Setup() : cdMo(0, 0, 0.75, 0, 0, 0), cMo0(0.1, -0.05, 1.0, vpMath::rad(5), vpMath::rad(-5), vpMath::rad(20))
  {
    point[0].setWorldCoordinates(-0.1, -0.1, 0);
    point[1].setWorldCoordinates(0.1, -0.1, 0);
    point[2].setWorldCoordinates(0.1, 0.1, 0);
    point[3].setWorldCoordinates(-0.1, 0.1, 0);
  }
};

static std::string vecJ(const vpColVector &v) { return Json::vec(v); }

struct Probe { std::string label; vpColVector q, dq; };

// Run a servo. If useSec, qdot = qdot1 + secondaryTaskJointLimitAvoidance(q, qdot1, qmin, qmax) with the
// header defaults (rho = 0.1, rho1 = 0.3, lambda_tune = 0.7). probeKs: iterations at which the task state
// (J1, e, I-WpW, P) is dumped and extra probes are evaluated.
static std::string run(const std::string &name, bool useSec, const vpColVector &qmin, const vpColVector &qmax,
                       int limitedJoint, const std::vector<int> &probeKs,
                       const std::vector<std::vector<Probe> > &probesAtK, int maxIter = 4000, double stopThr = 1e-6)
{
  Setup S;
  vpMatrix J = makeJ();
  vpVelocityTwistMatrix cVe; // identity
  vpServo task;
  task.setServo(vpServo::EYEINHAND_L_cVe_eJe);
  task.setInteractionMatrixType(vpServo::CURRENT);
  task.setLambda(0.5);
  vpFeaturePoint p[4], pd[4];
  vpHomogeneousMatrix cMo = S.cMo0;
  for (unsigned i = 0; i < 4; i++) {
    S.point[i].track(S.cdMo); vpFeatureBuilder::create(pd[i], S.point[i]);
    S.point[i].track(cMo); vpFeatureBuilder::create(p[i], S.point[i]);
    task.addFeature(p[i], pd[i]);
  }
  task.set_cVe(cVe);
  task.set_eJe(J);

  vpSimulatorCamera robot;
  robot.setSamplingTime(DT);
  robot.setMaxTranslationVelocity(1e12); robot.setMaxRotationVelocity(1e12);
  vpHomogeneousMatrix wMc; robot.getPosition(wMc);
  vpHomogeneousMatrix wMo = wMc * cMo;

  vpColVector q(NJ, 0.0);
  std::vector<std::string> qs, qds, qd1s, secs, es;
  std::vector<double> enorm, bs, Pjj;
  std::vector<int> viol, active;
  std::vector<double> qmaxRun(NJ, -1e300), qminRun(NJ, 1e300);
  double closest = 1e300; int kClosest = -1; // min over k of distance of limited joint to nearest limit
  double worstViolation = 0; int nViol = 0, firstViol = -1;
  int kConv = -1;
  std::ostringstream probesOut; bool firstProbe = true;
  std::string poseConv, qConv, poseAfter;
  for (int k = 0; k < maxIter; k++) {
    robot.getPosition(wMc);
    cMo = wMc.inverse() * wMo;
    for (unsigned i = 0; i < 4; i++) { S.point[i].track(cMo); vpFeatureBuilder::create(p[i], S.point[i]); }
    task.set_cVe(cVe);
    task.set_eJe(J);
    vpColVector qdot1 = task.computeControlLaw();
    double en = std::sqrt(task.getError().sumSquare());
    vpColVector sec(NJ, 0.0);
    double bLJ = NAN, PjjLJ = NAN;
    if (useSec) {
      sec = task.secondaryTaskJointLimitAvoidance(q, qdot1, qmin, qmax);
      if (limitedJoint >= 0) {
        PjjLJ = task.getLargeP()[limitedJoint][limitedJoint];
        double R = qmax[limitedJoint] - qmin[limitedJoint];
        double qj = q[limitedJoint];
        if (!(qj > qmin[limitedJoint] + 0.1 * R && qj < qmax[limitedJoint] - 0.1 * R))
          bLJ = std::fabs(qdot1[limitedJoint]) / std::fabs(PjjLJ);
      }
    }
    bs.push_back(bLJ); Pjj.push_back(PjjLJ);
    vpColVector qdot = qdot1 + sec;

    // record
    qs.push_back(vecJ(q)); qds.push_back(vecJ(qdot)); qd1s.push_back(vecJ(qdot1)); secs.push_back(vecJ(sec));
    es.push_back(vecJ(task.getError()));
    enorm.push_back(en);
    int v = 0;
    for (int j = 0; j < NJ; j++) {
      if (q[j] > qmax[j] || q[j] < qmin[j]) v = 1;
      qmaxRun[j] = std::max(qmaxRun[j], q[j]); qminRun[j] = std::min(qminRun[j], q[j]);
    }
    viol.push_back(v);
    if (v) { nViol++; if (firstViol < 0) firstViol = k; }
    bool act = false; for (int j = 0; j < NJ; j++) if (sec[j] != 0.0) act = true;
    active.push_back(act ? 1 : 0);
    if (limitedJoint >= 0) {
      double d = std::min(qmax[limitedJoint] - q[limitedJoint], q[limitedJoint] - qmin[limitedJoint]);
      if (d < closest) { closest = d; kClosest = k; }
      worstViolation = std::max(worstViolation, std::max(q[limitedJoint] - qmax[limitedJoint], qmin[limitedJoint] - q[limitedJoint]));
    }

    // task-state dump and probes
    for (size_t pk = 0; pk < probeKs.size(); pk++) {
      if (probeKs[pk] != k) continue;
      vpMatrix J1 = task.getTaskJacobian();
      vpMatrix IWpW = task.getI_WpW();
      // the run's own call (q_k, qdot1_k)
      vpColVector own = task.secondaryTaskJointLimitAvoidance(q, qdot1, qmin, qmax);
      vpMatrix P = task.getLargeP();
      std::ostringstream o;
      o << "{\"k\": " << k << ", \"run\": " << Json::str(name)
        << ", \"e_norm\": " << Json::num(en)
        << ", \"error\": " << vecJ(task.getError())
        << ", \"L\": " << Json::mat(task.getInteractionMatrix())
        << ", \"J1\": " << Json::mat(J1)
        << ", \"I_WpW\": " << Json::mat(IWpW)
        << ", \"P_large\": " << Json::mat(P)
        << ", \"q\": " << vecJ(q) << ", \"qdot_primary\": " << vecJ(qdot1)
        << ", \"sec_own\": " << vecJ(own)
        << ", \"qmin\": " << vecJ(qmin) << ", \"qmax\": " << vecJ(qmax)
        << ", \"probes\": [";
      for (size_t i = 0; i < probesAtK[pk].size(); i++) {
        const Probe &pr = probesAtK[pk][i];
        vpColVector r = task.secondaryTaskJointLimitAvoidance(pr.q, pr.dq, qmin, qmax);
        o << (i ? ", " : "") << "{\"label\": " << Json::str(pr.label) << ", \"q\": " << vecJ(pr.q)
          << ", \"dq\": " << vecJ(pr.dq) << ", \"sec\": " << vecJ(r) << "}";
      }
      // non-default parameters probe
      if (!probesAtK[pk].empty()) {
        const Probe &pr = probesAtK[pk][0];
        vpColVector r = task.secondaryTaskJointLimitAvoidance(pr.q, pr.dq, qmin, qmax, 0.2, 0.5, 0.3);
        o << ", {\"label\": " << Json::str(pr.label + " | rho=0.2, rho1=0.5, lambda_tune=0.3") << ", \"q\": " << vecJ(pr.q)
          << ", \"dq\": " << vecJ(pr.dq) << ", \"rho\": 0.2, \"rho1\": 0.5, \"lambda_tune\": 0.3, \"sec\": " << vecJ(r) << "}";
      }
      o << "]}";
      probesOut << (firstProbe ? "" : ",\n") << o.str(); firstProbe = false;
    }

    // apply
    vpColVector vc = cVe * (J * qdot);
    robot.setVelocity(vpRobot::CAMERA_FRAME, vc);
    q = q + qdot * DT;
    if (en < stopThr) {
      kConv = k; poseConv = poseJson(cMo);
      robot.getPosition(wMc); poseAfter = poseJson(wMc.inverse() * wMo); qConv = vecJ(q);
      break;
    }
  }
  std::vector<double> rmin(qminRun), rmax(qmaxRun);
  std::ostringstream o;
  o << "{\"name\": " << Json::str(name) << ", \"secondary_task\": " << (useSec ? "true" : "false")
    << ", \"qmin\": " << vecJ(qmin) << ", \"qmax\": " << vecJ(qmax)
    << ", \"limited_joint_index0\": " << limitedJoint
    << ", \"k_first_e_below_1e-6\": " << kConv
    << ", \"first_k_below\": {\"1e-2\": " << firstBelow(enorm, 1e-2) << ", \"1e-4\": " << firstBelow(enorm, 1e-4)
    << ", \"1e-6\": " << firstBelow(enorm, 1e-6) << "}"
    << ", \"iterations_run\": " << enorm.size()
    << ", \"q_after_last_velocity\": " << (qConv.empty() ? vecJ(q) : qConv)
    << ", \"cMo_at_convergence_k\": " << (poseConv.empty() ? "null" : poseConv)
    << ", \"cMo_after_last_velocity\": " << (poseAfter.empty() ? "null" : poseAfter)
    << ", \"joint_min_over_run\": " << Json::vec(rmin) << ", \"joint_max_over_run\": " << Json::vec(rmax)
    << ", \"n_iterations_with_violation\": " << nViol << ", \"first_k_violation\": " << firstViol
    << ", \"limited_joint_closest_distance_to_limit\": " << (limitedJoint >= 0 ? Json::num(closest) : "null")
    << ", \"limited_joint_k_closest\": " << kClosest
    << ", \"limited_joint_max_violation\": " << (limitedJoint >= 0 ? Json::num(worstViolation) : "null")
    << ", \"n_iterations_secondary_nonzero\": " << std::count(active.begin(), active.end(), 1)
    << ", \"k_secondary_nonzero\": " << Json::ivec([&] { std::vector<int> a; for (size_t i = 0; i < active.size(); i++) if (active[i]) a.push_back((int)i); return a; }())
    << ", \"e_norm_per_iter\": " << Json::vec(enorm)
    << ", \"violation_per_iter\": " << Json::ivec(viol)
    << ", \"limited_joint_P_large_diag_per_iter\": " << Json::vec(Pjj)
    << ", \"limited_joint_b_per_iter\": " << Json::vec(bs);
  auto arr = [&](const char *key, const std::vector<std::string> &v) {
    o << ", \"" << key << "\": [";
    for (size_t i = 0; i < v.size(); i++) o << (i ? ", " : "") << v[i];
    o << "]";
  };
  arr("q_per_iter", qs); arr("qdot_per_iter", qds); arr("qdot_primary_per_iter", qd1s); arr("sec_per_iter", secs);
  arr("error_per_iter", es);
  o << ", \"task_state_dumps\": [" << probesOut.str() << "]}";
  return o.str();
}

int main(int argc, char **argv)
{
  vpColVector bigMin(NJ, -10.0), bigMax(NJ, 10.0);
  if (argc > 1 && std::string(argv[1]) == "explore") {
    std::cout << run("explore", false, bigMin, bigMax, -1, {}, {}) << std::endl;
    return 0;
  }
  // limits chosen from the exploration run (see RESULTS.md)
  int LJ = LIMITED_JOINT;
  vpColVector qmin = bigMin, qmax = bigMax;
  qmin[LJ] = LIM_MIN; qmax[LJ] = LIM_MAX;
  // second, tighter limit for the same joint: exposes the 3.5 'b < 1' guard (ViSP issue #1946)
  vpColVector qmin2 = bigMin, qmax2 = bigMax;
  qmin2[LJ] = -0.05; qmax2[LJ] = 0.05;

  auto mk = [](std::initializer_list<double> l) { vpColVector v(NJ); int i = 0; for (double x : l) v[i++] = x; return v; };
  (void)mk;
  // probes (hand-made q, dq) evaluated in the task state of chosen iterations
  double R = LIM_MAX - LIM_MIN;
  double l0max = LIM_MAX - 0.1 * R, l1max = l0max + 0.03 * R, l0min = LIM_MIN + 0.1 * R, l1min = l0min - 0.03 * R;
  auto probeSet = [&](void) {
    std::vector<Probe> P;
    vpColVector z(NJ, 0.0);
    vpColVector dq(NJ); for (int j = 0; j < NJ; j++) dq[j] = 0.01 * (j + 1) * ((j % 2) ? -1 : 1); // (0.01,-0.02,0.03,-0.04,0.05,-0.06,0.07)
    Probe a; a.label = "limited joint in C2 (max side), q = l0max + 0.5*(l1max-l0max), dq_j = +0.05";
    a.q = z; a.q[LJ] = l0max + 0.5 * (l1max - l0max); a.dq = dq; a.dq[LJ] = 0.05; P.push_back(a);
    Probe b = a; b.label = "limited joint in C1 (max side), q = l1max + 0.01*R, dq_j = +0.05"; b.q[LJ] = l1max + 0.01 * R; P.push_back(b);
    Probe c = a; c.label = "limited joint in C2 (min side), q = l0min - 0.25*(l0min-l1min), dq_j = -0.05"; c.q[LJ] = l0min - 0.25 * (l0min - l1min); c.dq[LJ] = -0.05; P.push_back(c);
    Probe d = a; d.label = "limited joint in C1, large |dq_j| = 2 (b >= 1 -> ignored in 3.5)"; d.q = b.q; d.dq[LJ] = 2.0; P.push_back(d);
    Probe e = a; e.label = "limited joint in C2, moving away from the limit, dq_j = -0.05"; e.dq[LJ] = -0.05; P.push_back(e);
    Probe f = a; f.label = "limited joint in C2, dq_j = 0 (b = 0)"; f.dq[LJ] = 0.0; P.push_back(f);
    // two joints in the activation zone: LJ (b<1) and another joint (index 6, generous limits +-10 -> l0max = 8,
    // l1max = 8.6) placed at 8.3 (C2) with |dq| = 5 (b >= 1): in 3.5 the stale q2_i of the previous joint is added again
    Probe g = a; g.label = "two joints in zone: LJ in C2 with b<1, joint 6 at 8.3 (C2) with dq6 = 5 (b>=1): stale-q2_i bug";
    g.q[6] = 8.3; g.dq[6] = 5.0; P.push_back(g);
    Probe h = g; h.label = "same as previous but dq6 = 0.05 (b<1): both contributions computed"; h.dq[6] = 0.05; P.push_back(h);
    Probe i = a; i.label = "q exactly at l0max (boundary: g_jj = 0, b = inf -> ignored)"; i.q[LJ] = l0max; P.push_back(i);
    return P;
  };
  std::vector<int> pk = {0, 10, 25, 35, PROBE_K_LATE};
  std::vector<std::vector<Probe> > pp = {probeSet(), probeSet(), probeSet(), probeSet(), probeSet()};
  std::cout << "{\"case\": \"J\", \"visp_version\": \"" << VISP_VERSION_MAJOR << "." << VISP_VERSION_MINOR << "."
            << VISP_VERSION_PATCH << "\", \"dt\": " << DT << ", \"eJe\": " << Json::mat(makeJ())
            << ", \"zones_limited_joint\": {\"l0min\": " << Json::num(l0min) << ", \"l1min\": " << Json::num(l1min)
            << ", \"l0max\": " << Json::num(l0max) << ", \"l1max\": " << Json::num(l1max) << "}"
            << ", \"runs\": [\n"
            << run("J_primary_only_generous_limits", false, bigMin, bigMax, -1, {}, {}) << ",\n"
            << run("J_primary_only_with_limit", false, qmin, qmax, LJ, {0, 10}, {{}, {}}) << ",\n"
            << run("J_with_joint_limit_avoidance", true, qmin, qmax, LJ, pk, pp) << ",\n"
            << run("J_tight_primary_only", false, qmin2, qmax2, LJ, {}, {}) << ",\n"
            << run("J_tight_with_joint_limit_avoidance", true, qmin2, qmax2, LJ, {0, 10, 20}, {{}, {}, {}}) << "\n]}\n";
  return 0;
}
