// Times VAMP's RRT-Connect (and its simplifier) on an armbench-scene/1 task converted by
// `peer-task task` (the crate's bin).
//
//   vamp-peer TASK.txt [RUNS=30] [WARMUP=2] [BALL_SPACING_M=0.03] [PATHS.txt|""] [reset]
//
// Prints the median and least planning time (VAMP's `result.nanoseconds`, its internal
// planning time) with the goal IK's time added, the simplifier's time, and writes every
// simplified path to PATHS.txt for `peer-task check`.
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <vamp/collision/factory.hh>
#include <vamp/planning/rrtc.hh>
#include <vamp/planning/simplify.hh>
#include <vamp/random/halton.hh>

#include "human_arm.hh"
#include "task.hh"

using Robot = vamp::robots::HumanArm;
static constexpr std::size_t rake = vamp::FloatVectorWidth;
using EnvironmentInput = vamp::collision::Environment<float>;
using EnvironmentVector = vamp::collision::Environment<vamp::FloatVector<rake>>;
using RRTC = vamp::planning::RRTC<Robot, rake, Robot::resolution>;

auto main(int argc, char **argv) -> int
{
    if (argc < 2)
    {
        std::cerr << "usage: vamp-peer TASK.txt [runs] [warmup] [spacing] [paths.txt] [reset]\n";
        return 2;
    }
    const int runs = argc > 2 ? std::stoi(argv[2]) : 30;
    const int warmup = argc > 3 ? std::stoi(argv[3]) : 2;
    const float spacing = argc > 4 ? std::stof(argv[4]) : 0.03F;
    const std::string paths_out = argc > 5 ? argv[5] : "";
    // "reset": every run starts the Halton sequence afresh (all runs then plan alike);
    // otherwise the sequence runs on, so each run samples differently.
    const bool reset = argc > 6 and std::string(argv[6]) == "reset";

    peers::Task task;
    try
    {
        task = peers::read_task(argv[1]);
    }
    catch (const std::exception &e)
    {
        std::cerr << "vamp-peer: " << e.what() << "\n";
        return 2;
    }
    EnvironmentInput environment;
    for (int i = 0; i < 3; ++i)
    {
        Robot::shoulder[i] = task.shoulder[i];
        Robot::length[i] = task.length[i];
    }
    Robot::radius = task.radius;
    for (int i = 0; i < 7; ++i)
    {
        Robot::lows[i] = task.limits[2 * i];
        Robot::spans[i] = task.limits[2 * i + 1] - task.limits[2 * i];
    }
    for (const auto &b : task.boxes)
    {
        const auto &q = b.quat_wxyz;
        const Eigen::Matrix3f m = Eigen::Quaternionf(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
        environment.cuboids.emplace_back(
            b.center[0], b.center[1], b.center[2], m(0, 0), m(1, 0), m(2, 0), m(0, 1), m(1, 1), m(2, 1),
            m(0, 2), m(1, 2), m(2, 2), b.half[0], b.half[1], b.half[2]);
    }
    for (const auto &b : task.balls)
    {
        environment.spheres.emplace_back(
            vamp::collision::factory::sphere::flat(b.center[0], b.center[1], b.center[2], b.radius));
    }
    const double goal_ik_us = task.goal_ik_us;
    for (std::size_t i = 7; i < Robot::spans.size(); ++i)
    {
        Robot::spans[i] = 1;
    }
    Robot::configure(spacing);
    environment.sort();
    const EnvironmentVector env_v(environment);

    const auto to_config = [](const std::array<double, 7> &a)
    {
        std::array<float, 7> f{};
        std::copy(a.begin(), a.end(), f.begin());
        return Robot::Configuration(f);
    };
    std::vector<Robot::Configuration> goal_configs;
    for (const auto &g : task.goals)
    {
        goal_configs.push_back(to_config(g));
    }
    const auto start_config = to_config(task.start);

    vamp::planning::RRTCSettings settings;
    vamp::planning::SimplifySettings simplify_settings;
    auto rng = std::make_shared<vamp::rng::Halton<Robot>>();

    std::vector<double> plan_us, simplify_us, iterations;
    int failures = 0;
    std::ofstream paths;
    if (not paths_out.empty())
    {
        paths.open(paths_out);
    }
    for (int run = 0; run < warmup + runs; ++run)
    {
        if (reset)
        {
            rng->reset();
        }
        auto result = RRTC::solve(start_config, goal_configs, env_v, settings, rng);
        if (result.path.empty())
        {
            failures += run >= warmup;
            continue;
        }
        auto simple = vamp::planning::simplify<Robot, rake, Robot::resolution>(
            result.path, env_v, simplify_settings, rng);
        if (run < warmup)
        {
            continue;
        }
        plan_us.push_back(result.nanoseconds * 1e-3);
        simplify_us.push_back(simple.nanoseconds * 1e-3);
        iterations.push_back(result.iterations);
        if (paths.is_open())
        {
            for (const auto &c : simple.path)
            {
                peers::write_posture<float>(paths, c.to_array());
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
        "balls %zu (radius %.4f %.4f %.4f) goals %zu runs %zu failures %d  plan_us median %.2f min %.2f  "
        "iterations median %.0f  simplify_us median %.2f  goal_ik_us %.2f  plan+ik_us %.2f\n",
        Robot::n_balls(), Robot::ball_radius[0], Robot::ball_radius[1], Robot::ball_radius[2], task.goals.size(),
        plan_us.size(), failures, peers::median(plan_us), *std::min_element(plan_us.begin(), plan_us.end()),
        peers::median(iterations), peers::median(simplify_us), goal_ik_us, peers::median(plan_us) + goal_ik_us);
    return 0;
}
