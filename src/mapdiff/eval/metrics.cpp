#include "mapdiff/core/point_cloud.hpp"
