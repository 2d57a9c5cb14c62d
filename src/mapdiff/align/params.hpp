#pragma once
// AlignConfig's parameter table, for `key=value` settings from the CLI (`mapdiff align --set`,
// `detect --align-set`) and keyword arguments from the bindings, parsed one way for both.

#include <vector>

#include "mapdiff/align/align.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::align {

const std::vector<Param<AlignConfig>>& align_params();
// Settings applied over the defaults, then validated; an unknown key, a malformed value or an
// invalid config is an error naming it.
Expected<AlignConfig> configure_align(const Settings& settings);

}  // namespace mapdiff::align
