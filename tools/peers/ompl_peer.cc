// Times OMPL's RRT-Connect (and its path simplifier) on a task from `peer-task task`, the
// arm's capsules checked exactly against the task's boxes and spheres.
//
//   ompl-peer TASK.txt [RUNS=30] [WARMUP=2] [PATHS.txt|""]
//
// OMPL's defaults throughout: a real vector space bounded by the joint limits, RRT-Connect's
// range of 0.2 of the space's extent, motions checked every 0.01 of it, its random seed set
// once (so runs differ from each other and the whole run repeats). Prints the median and least
// planning time (`SimpleSetup::solve`, the planner set up beforehand, its one-second limit
// tested in its loop) with the goal IK's time
// added, the simplifier's time, and writes the simplified paths for `peer-task check`.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <ompl/base/goals/GoalStates.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include "task.hh"

namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace
{
    struct V3
    {
        double x, y, z;
    };
    auto operator+(V3 a, V3 b) -> V3 { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
    auto operator-(V3 a, V3 b) -> V3 { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
    auto operator*(double s, V3 a) -> V3 { return {s * a.x, s * a.y, s * a.z}; }
    auto dot(V3 a, V3 b) -> double { return a.x * b.x + a.y * b.y + a.z * b.z; }

    // An obstacle box in its own frame: centre, axes (rows of R^T), half extents, and the
    // radius of its bounding ball for a cheap first test.
    struct LocalBox
    {
        V3 c, ax[3];
        double h[3], bound;
    };

    // Squared distance from the segment a + t d (t in [0, 1]) to the box [-h, h], both in the
    // box's frame. Per axis the squared excess over the slab is a convex quadratic between the
    // points where the segment crosses the slab's faces, so the minimum is found exactly on
    // each piece between those points.
    auto segment_box_sq(const double a[3], const double d[3], const double h[3]) -> double
    {
        double cuts[8] = {0.0, 1.0};
        int n = 2;
        for (int i = 0; i < 3; ++i)
        {
            if (d[i] != 0.0)
            {
                for (double face : {-h[i], h[i]})
                {
                    const double t = (face - a[i]) / d[i];
                    if (t > 0.0 and t < 1.0)
                    {
                        cuts[n++] = t;
                    }
                }
            }
        }
        std::sort(cuts, cuts + n);
        double best = INFINITY;
        for (int k = 0; k + 1 < n; ++k)
        {
            const double lo = cuts[k], hi = cuts[k + 1], mid = 0.5 * (lo + hi);
            // On this piece each axis is below, inside or above its slab throughout.
            double sdd = 0, scd = 0;
            double c[3] = {0, 0, 0}, dd[3] = {0, 0, 0};
            for (int i = 0; i < 3; ++i)
            {
                const double p = a[i] + mid * d[i];
                if (p > h[i])
                {
                    c[i] = a[i] - h[i];
                }
                else if (p < -h[i])
                {
                    c[i] = a[i] + h[i];
                }
                else
                {
                    continue;
                }
                dd[i] = d[i];
                sdd += d[i] * d[i];
                scd += c[i] * d[i];
            }
            const double t = sdd > 0 ? std::clamp(-scd / sdd, lo, hi) : lo;
            double f = 0;
            for (int i = 0; i < 3; ++i)
            {
                const double e = c[i] + t * dd[i];
                f += e * e;
            }
            best = std::min(best, f);
        }
        return best;
    }

    struct Checker
    {
        peers::Task task;
        std::vector<LocalBox> boxes;

        explicit Checker(peers::Task t) : task(std::move(t))
        {
            for (const auto &b : task.boxes)
            {
                const double w = b.quat_wxyz[0], x = b.quat_wxyz[1], y = b.quat_wxyz[2], z = b.quat_wxyz[3];
                const double n = std::sqrt(w * w + x * x + y * y + z * z);
                const double qw = w / n, qx = x / n, qy = y / n, qz = z / n;
                LocalBox l{};
                l.c = {b.center[0], b.center[1], b.center[2]};
                // Columns of the rotation matrix = the box's axes in the world.
                l.ax[0] = {1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qw * qz), 2 * (qx * qz - qw * qy)};
                l.ax[1] = {2 * (qx * qy - qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz + qw * qx)};
                l.ax[2] = {2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)};
                for (int i = 0; i < 3; ++i)
                {
                    l.h[i] = b.half[i];
                }
                l.bound = std::sqrt(l.h[0] * l.h[0] + l.h[1] * l.h[1] + l.h[2] * l.h[2]);
                boxes.push_back(l);
            }
        }

        // The format's forward kinematics: shoulder, elbow, wrist, hand tip.
        void joints(const double *q, V3 p[4]) const
        {
            const double s0 = std::sin(q[0]), c0 = std::cos(q[0]), s1 = std::sin(q[1]), c1 = std::cos(q[1]);
            const double s2 = std::sin(q[2]), c2 = std::cos(q[2]), s3 = std::sin(q[3]), c3 = std::cos(q[3]);
            const V3 a0{c0, 0, s0}, a1{s0 * s1, c1, -c0 * s1}, a2{-s0 * c1, s1, c0 * c1};
            const V3 r0 = c2 * a0 + s2 * a1, r1 = c2 * a1 - s2 * a0, r2 = a2;
            const V3 f0 = c3 * r0 + s3 * r2, f2 = c3 * r2 - s3 * r0;
            const double s4 = std::sin(q[4]), c4 = std::cos(q[4]), s5 = std::sin(q[5]), c5 = std::cos(q[5]);
            const double s6 = std::sin(q[6]), c6 = std::cos(q[6]);
            const double w = s5 * c6, vx = c4 * w - s4 * s6, vy = s4 * w + c4 * s6, vz = -c5 * c6;
            p[0] = {task.shoulder[0], task.shoulder[1], task.shoulder[2]};
            p[1] = p[0] - task.length[0] * a2;
            p[2] = p[1] - task.length[1] * f2;
            p[3] = p[2] + task.length[2] * (vx * f0 + vy * r1 + vz * f2);
        }

        auto link_blocked(V3 a, V3 b) const -> bool
        {
            const double r = task.radius;
            const V3 d = b - a, m = a + 0.5 * d;
            const double half = 0.5 * std::sqrt(dot(d, d));
            for (const auto &box : boxes)
            {
                const V3 e = m - box.c;
                const double reach = half + box.bound + r;
                if (dot(e, e) > reach * reach)
                {
                    continue;
                }
                const V3 la = a - box.c;
                const double pa[3] = {dot(la, box.ax[0]), dot(la, box.ax[1]), dot(la, box.ax[2])};
                const double pd[3] = {dot(d, box.ax[0]), dot(d, box.ax[1]), dot(d, box.ax[2])};
                if (segment_box_sq(pa, pd, box.h) <= r * r)
                {
                    return true;
                }
            }
            for (const auto &ball : task.balls)
            {
                const V3 c{ball.center[0], ball.center[1], ball.center[2]};
                const double dd = dot(d, d);
                const double t = dd > 0 ? std::clamp(dot(c - a, d) / dd, 0.0, 1.0) : 0.0;
                const V3 e = a + t * d - c;
                const double reach = r + ball.radius;
                if (dot(e, e) <= reach * reach)
                {
                    return true;
                }
            }
            return false;
        }

        auto valid(const double *q) const -> bool
        {
            V3 p[4];
            joints(q, p);
            // The hand first, then the forearm: the distal links meet obstacles first.
            return not(link_blocked(p[2], p[3]) or link_blocked(p[1], p[2]) or link_blocked(p[0], p[1]));
        }
    };

}  // namespace

auto main(int argc, char **argv) -> int
{
    if (argc < 2)
    {
        std::cerr << "usage: ompl-peer TASK.txt [runs] [warmup] [paths.txt]\n";
        return 2;
    }
    const int runs = argc > 2 ? std::stoi(argv[2]) : 30;
    const int warmup = argc > 3 ? std::stoi(argv[3]) : 2;
    const std::string paths_out = argc > 4 ? argv[4] : "";
    peers::Task task;
    try
    {
        task = peers::read_task(argv[1]);
    }
    catch (const std::exception &e)
    {
        std::cerr << "ompl-peer: " << e.what() << "\n";
        return 2;
    }
    ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
    ompl::RNG::setSeed(1);
    const auto checker = std::make_shared<Checker>(task);

    auto space = std::make_shared<ob::RealVectorStateSpace>(7);
    ob::RealVectorBounds bounds(7);
    for (int i = 0; i < 7; ++i)
    {
        bounds.setLow(i, task.limits[2 * i]);
        bounds.setHigh(i, task.limits[2 * i + 1]);
    }
    space->setBounds(bounds);
    og::SimpleSetup ss(space);
    ss.setStateValidityChecker([checker](const ob::State *s)
                               { return checker->valid(s->as<ob::RealVectorStateSpace::StateType>()->values); });
    ob::ScopedState<> start(space);
    for (int i = 0; i < 7; ++i)
    {
        start[i] = task.start[i];
    }
    ss.setStartState(start);
    auto goal = std::make_shared<ob::GoalStates>(ss.getSpaceInformation());
    for (const auto &g : task.goals)
    {
        ob::ScopedState<> s(space);
        for (int i = 0; i < 7; ++i)
        {
            s[i] = g[i];
        }
        goal->addState(s);
    }
    ss.setGoal(goal);
    ss.setPlanner(std::make_shared<og::RRTConnect>(ss.getSpaceInformation()));
    ss.setup();

    std::vector<double> plan_us, simplify_us;
    int failures = 0;
    std::ofstream paths;
    if (not paths_out.empty())
    {
        paths.open(paths_out);
    }
    for (int run = 0; run < warmup + runs; ++run)
    {
        ss.clear();
        const auto t0 = std::chrono::steady_clock::now();
        // A one-second limit tested in the planner's loop: `solve(seconds)` would start a
        // timer thread per call, about a millisecond here, which is not planning.
        const auto deadline = t0 + std::chrono::seconds(1);
        const auto solved = ss.solve(ob::PlannerTerminationCondition(
            [deadline] { return std::chrono::steady_clock::now() > deadline; }));
        const auto t1 = std::chrono::steady_clock::now();
        if (solved != ob::PlannerStatus::EXACT_SOLUTION)
        {
            failures += run >= warmup;
            continue;
        }
        ss.simplifySolution();
        const auto t2 = std::chrono::steady_clock::now();
        if (run < warmup)
        {
            continue;
        }
        plan_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
        simplify_us.push_back(std::chrono::duration<double, std::micro>(t2 - t1).count());
        if (paths.is_open())
        {
            for (const auto *s : ss.getSolutionPath().getStates())
            {
                peers::write_posture<double>(paths, s->as<ob::RealVectorStateSpace::StateType>()->values);
            }
            paths << '\n';
        }
    }
    if (plan_us.empty())
    {
        std::printf("failures %d of %d\n", failures, runs);
        return 1;
    }
    std::printf(
        "goals %zu runs %zu failures %d  plan_us median %.2f min %.2f  simplify_us median %.2f  goal_ik_us %.2f  "
        "plan+ik_us %.2f\n",
        task.goals.size(), plan_us.size(), failures, peers::median(plan_us), *std::min_element(plan_us.begin(), plan_us.end()),
        peers::median(simplify_us), task.goal_ik_us, peers::median(plan_us) + task.goal_ik_us);
    return 0;
}
