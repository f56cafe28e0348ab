// A stand-in for pdqsort (github.com/orlp/pdqsort), which the package registries do not
// carry: the same interface over std::sort. VAMP's headers include it, but its RRT-Connect
// and simplifier never sort with it (its roadmap planners and point-cloud filters do).
#pragma once
#include <algorithm>
#include <functional>

template <class Iter, class Compare>
inline void pdqsort(Iter begin, Iter end, Compare comp)
{
    std::sort(begin, end, comp);
}
template <class Iter>
inline void pdqsort(Iter begin, Iter end)
{
    std::sort(begin, end);
}
template <class Iter, class Compare>
inline void pdqsort_branchless(Iter begin, Iter end, Compare comp)
{
    std::sort(begin, end, comp);
}
template <class Iter>
inline void pdqsort_branchless(Iter begin, Iter end)
{
    std::sort(begin, end);
}
