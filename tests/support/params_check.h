#pragma once
/// \file params_check.h
/// The one check of every parameter struct's validate() (STYLE: a bad value is refused with
/// InvalidParameter naming the field).

#include <gtest/gtest.h>

#include <string>

#include "core/errors.h"

namespace ctmesh::test {

/// `p.validate()` throws InvalidParameter and its message names `field`.
template <class Params>
void expect_invalid_field(const Params& p, const std::string& field) {
  try {
    p.validate();
    ADD_FAILURE() << "validate() accepted a bad " << field;
  } catch (const InvalidParameter& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

}  // namespace ctmesh::test
