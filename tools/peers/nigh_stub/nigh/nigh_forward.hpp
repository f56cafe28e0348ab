// A linear-scan stand-in for nigh (github.com/KavrakiLab/nigh), which cannot be fetched
// here. nigh's KDTreeBatch<128> scans its first 128 points linearly before it splits, so on
// trees this small (tens of nodes) the answers and the work are those of nigh itself.
#pragma once
#include <cstddef>
#include <optional>
#include <utility>
#include <vector>

namespace unc::robotics::nigh
{
    struct NoThreadSafety
    {
    };
    template <std::size_t batch>
    struct KDTreeBatch
    {
    };
    namespace metric
    {
        template <int p>
        struct LP
        {
        };
        template <typename Type, typename Metric>
        struct Space;
    }  // namespace metric

    template <typename T, typename Space, typename KeyFn, typename Concurrency, typename Strategy>
    class Nigh
    {
        using Distance = typename Space::Distance;
        std::vector<T> nodes_;
        KeyFn key_;

    public:
        void insert(const T &t)
        {
            nodes_.push_back(t);
        }
        [[nodiscard]] auto size() const -> std::size_t
        {
            return nodes_.size();
        }
        template <typename Key>
        auto nearest(const Key &k) const -> std::optional<std::pair<T, Distance>>
        {
            if (nodes_.empty())
            {
                return std::nullopt;
            }
            std::size_t best = 0;
            Distance best_d = Space::distance(key_(nodes_[0]), k);
            for (std::size_t i = 1; i < nodes_.size(); ++i)
            {
                const Distance d = Space::distance(key_(nodes_[i]), k);
                if (d < best_d)
                {
                    best_d = d;
                    best = i;
                }
            }
            return std::make_pair(nodes_[best], best_d);
        }
    };
}  // namespace unc::robotics::nigh
