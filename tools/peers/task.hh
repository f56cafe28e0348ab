// The task text that `peer-task task` (the crate's bin) writes from an armbench-scene/1 file:
// the arm, boxes and spheres, the start, the free goal postures and the goal IK's time.
#pragma once

#include <algorithm>
#include <array>
#include <fstream>
#include <limits>
#include <ostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace peers
{
    struct Box
    {
        double center[3], half[3], quat_wxyz[4];
    };
    struct Ball
    {
        double center[3], radius;
    };
    struct Task
    {
        double shoulder[3]{}, length[3]{}, radius = 0;
        std::array<double, 14> limits{};
        std::array<double, 7> start{};
        std::vector<std::array<double, 7>> goals;
        std::vector<Box> boxes;
        std::vector<Ball> balls;
        double goal_ik_us = 0;
    };

    inline auto read_task(const std::string &path) -> Task
    {
        std::ifstream in(path);
        if (not in)
        {
            throw std::runtime_error("cannot read " + path);
        }
        Task t;
        std::string line;
        while (std::getline(in, line))
        {
            std::istringstream ls(line);
            std::string tag;
            ls >> tag;
            if (tag == "shoulder")
            {
                ls >> t.shoulder[0] >> t.shoulder[1] >> t.shoulder[2];
            }
            else if (tag == "lengths")
            {
                ls >> t.length[0] >> t.length[1] >> t.length[2];
            }
            else if (tag == "radius")
            {
                ls >> t.radius;
            }
            else if (tag == "limits")
            {
                for (auto &v : t.limits)
                {
                    ls >> v;
                }
            }
            else if (tag == "start" or tag == "goal")
            {
                std::array<double, 7> q{};
                for (auto &v : q)
                {
                    ls >> v;
                }
                if (tag == "start")
                {
                    t.start = q;
                }
                else
                {
                    t.goals.push_back(q);
                }
            }
            else if (tag == "box")
            {
                Box b{};
                ls >> b.center[0] >> b.center[1] >> b.center[2] >> b.half[0] >> b.half[1] >> b.half[2] >>
                    b.quat_wxyz[0] >> b.quat_wxyz[1] >> b.quat_wxyz[2] >> b.quat_wxyz[3];
                t.boxes.push_back(b);
            }
            else if (tag == "sphere")
            {
                Ball b{};
                ls >> b.center[0] >> b.center[1] >> b.center[2] >> b.radius;
                t.balls.push_back(b);
            }
            else if (tag == "goal_ik_us")
            {
                ls >> t.goal_ik_us;
            }
            if (ls.fail())
            {
                throw std::runtime_error("bad line in " + path + ": " + line);
            }
        }
        if (t.goals.empty() or t.radius <= 0)
        {
            throw std::runtime_error(path + " has no goal posture or no arm");
        }
        return t;
    }

    // One posture a line, at full precision, for `peer-task check`.
    template <typename Scalar, typename Indexable>
    inline void write_posture(std::ostream &out, const Indexable &q)
    {
        out.precision(std::numeric_limits<Scalar>::max_digits10);
        for (int i = 0; i < 7; ++i)
        {
            out << q[i] << (i < 6 ? ' ' : '\n');
        }
    }

    inline auto median(std::vector<double> v) -> double
    {
        std::sort(v.begin(), v.end());
        return v[v.size() / 2];
    }
}  // namespace peers
