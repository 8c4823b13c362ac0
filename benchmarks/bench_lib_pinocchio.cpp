// Pinocchio computing the free-floating root acceleration for prescribed joint
// accelerations (what spacegen's trunk_acc computes), timed on states read from a
// file. Built and run by benchmarks/bench_vs_libraries.py.
//
// The model is rebuilt from a text dump of the Pinocchio model that Pinocchio's own
// URDF parser made (joint types, placements, lumped inertias), so no URDF parser is
// needed here. Unbounded revolute joints (URDF "continuous") become the bounded
// ones of the same axis: the same dynamics, with an angle instead of (cos, sin).
//
// Routes (root acceleration a_r, local frame, Pinocchio's (v, w) order):
//   crba_rnea:      M = crba(q); tau0 = rnea(q, v, [0, qdd]);  M[:6,:6] a_r = -tau0[:6]
//   rnea_composite: tau0 = rnea(q, v, [0, qdd]); the composite inertia of the whole
//                   tree at the root, accumulated from data.liMi and model.inertias
//                   (crba's backward pass without its columns); Y_root a_r = -tau0[:6]
//
// Usage: bench_lib_pinocchio MODEL STATES NSTATES CALLS REPEATS OUT
//   STATES: float64, per state q (nq), v (nv), a (nv, root part ignored)
//   prints "ROUTE ns_per_call" lines (one per repeat and route, interleaved);
//   writes a_r of both routes (12 per state) to OUT.

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <Eigen/Cholesky>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

using namespace pinocchio;

static JointModel make_joint(const std::string &type, const Eigen::Vector3d &axis)
{
    if (type == "FF") return JointModelFreeFlyer();
    if (type == "RX" || type == "RUBX") return JointModelRX();
    if (type == "RY" || type == "RUBY") return JointModelRY();
    if (type == "RZ" || type == "RUBZ") return JointModelRZ();
    if (type == "RU" || type == "RUBU") return JointModelRevoluteUnaligned(axis);
    if (type == "PX") return JointModelPX();
    if (type == "PY") return JointModelPY();
    if (type == "PZ") return JointModelPZ();
    if (type == "PU") return JointModelPrismaticUnaligned(axis);
    throw std::runtime_error("unknown joint type " + type);
}

static Model read_model(const char *path)
{
    std::ifstream in(path);
    if (!in) throw std::runtime_error(std::string("cannot read ") + path);
    Model model;
    int n;
    in >> n;
    for (int k = 0; k < n; k++) {
        int parent;
        std::string type;
        Eigen::Vector3d axis, t, c;
        Eigen::Matrix3d R, I;
        double m;
        in >> parent >> type >> axis[0] >> axis[1] >> axis[2];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) in >> R(i, j);
        in >> t[0] >> t[1] >> t[2] >> m >> c[0] >> c[1] >> c[2];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) in >> I(i, j);
        JointIndex id = model.addJoint((JointIndex)parent, make_joint(type, axis), SE3(R, t),
                                       "j" + std::to_string(k + 1));
        model.appendBodyToJoint(id, Inertia(m, c, I), SE3::Identity());
    }
    Eigen::Vector3d g;
    in >> g[0] >> g[1] >> g[2];
    model.gravity = Motion(g, Eigen::Vector3d::Zero());
    if (!in) throw std::runtime_error(std::string("bad model file ") + path);
    return model;
}

struct CrbaRnea {
    Eigen::Matrix<double, 6, 1> operator()(const Model &model, Data &data, const Eigen::VectorXd &q,
                                           const Eigen::VectorXd &v, const Eigen::VectorXd &a) const
    {
        crba(model, data, q);
        rnea(model, data, q, v, a);
        Eigen::Matrix<double, 6, 6> M = data.M.topLeftCorner<6, 6>();
        return M.selfadjointView<Eigen::Upper>().llt().solve(-data.tau.head<6>());
    }
};

struct RneaComposite {
    mutable std::vector<Inertia> Y;
    Eigen::Matrix<double, 6, 1> operator()(const Model &model, Data &data, const Eigen::VectorXd &q,
                                           const Eigen::VectorXd &v, const Eigen::VectorXd &a) const
    {
        rnea(model, data, q, v, a);
        const JointIndex n = (JointIndex)model.njoints;
        if (Y.size() != n) Y.resize(n);
        for (JointIndex i = 1; i < n; i++) Y[i] = model.inertias[i];
        for (JointIndex i = n - 1; i > 1; i--) Y[model.parents[i]] += data.liMi[i].act(Y[i]);
        Eigen::Matrix<double, 6, 6> A = Y[1].matrix();
        return A.llt().solve(-data.tau.head<6>());
    }
};

int main(int argc, char **argv)
{
    if (argc != 7) {
        std::fprintf(stderr, "usage: %s MODEL STATES NSTATES CALLS REPEATS OUT\n", argv[0]);
        return 2;
    }
    Model model = read_model(argv[1]);
    Data data(model);
    const long ns = std::atol(argv[3]), calls = std::atol(argv[4]);
    const int repeats = std::atoi(argv[5]);
    const int nq = model.nq, nv = model.nv, ssize = nq + 2 * nv;
    std::vector<double> raw((size_t)(ssize * ns));
    FILE *fh = std::fopen(argv[2], "rb");
    if (!fh || std::fread(raw.data(), sizeof(double), raw.size(), fh) != raw.size()) {
        std::fprintf(stderr, "cannot read %s\n", argv[2]);
        return 1;
    }
    std::fclose(fh);
    std::vector<Eigen::VectorXd> Q, V, A;
    for (long s = 0; s < ns; s++) {
        const double *p = raw.data() + ssize * s;
        Q.push_back(Eigen::Map<const Eigen::VectorXd>(p, nq));
        V.push_back(Eigen::Map<const Eigen::VectorXd>(p + nq, nv));
        Eigen::VectorXd a = Eigen::Map<const Eigen::VectorXd>(p + nq + nv, nv);
        a.head<6>().setZero();
        A.push_back(a);
    }
    std::vector<double> out((size_t)(12 * ns));
    CrbaRnea route_a;
    RneaComposite route_c;
    double sink = 0.0;
    auto run = [&](auto &route, int slot) {
        auto t0 = std::chrono::steady_clock::now();
        for (long i = 0; i < calls; i++) {
            const long s = i % ns;
            Eigen::Matrix<double, 6, 1> ar = route(model, data, Q[s], V[s], A[s]);
            for (int k = 0; k < 6; k++) out[(size_t)(12 * s + 6 * slot + k)] = ar[k];
            sink += ar[0];
        }
        auto t1 = std::chrono::steady_clock::now();
        return std::chrono::duration<double, std::nano>(t1 - t0).count() / (double)calls;
    };
    for (int r = 0; r < repeats; r++) {
        std::printf("crba_rnea %.3f\n", run(route_a, 0));
        std::printf("rnea_composite %.3f\n", run(route_c, 1));
        std::fflush(stdout);
    }
    fh = std::fopen(argv[6], "wb");
    std::fwrite(out.data(), sizeof(double), out.size(), fh);
    std::fclose(fh);
    std::fprintf(stderr, "checksum %g\n", sink);
    return 0;
}
