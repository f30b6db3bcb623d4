# The Python module `test3r` (python/, pybind11) for Debian's /usr/bin/python3: the `python3`
# first on PATH may be another interpreter without numpy. Included before the libraries: the module
# is a shared object, so every library it links is built as position-independent code.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
if(Python3_FOUND)
  find_package(pybind11 CONFIG QUIET)
endif()
if(Python3_FOUND AND pybind11_FOUND)
  set(test3r_python_default ON)
else()
  set(test3r_python_default OFF)
endif()
option(TEST3R_PYTHON "Build the Python module (needs pybind11-dev and python3-dev)"
       ${test3r_python_default})
if(TEST3R_PYTHON)
  if(NOT (Python3_FOUND AND pybind11_FOUND))
    message(FATAL_ERROR "TEST3R_PYTHON needs python3-dev and pybind11-dev (scripts/setup.sh)")
  endif()
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
  # Executables too get -fPIC rather than -fPIE: they reuse test3r_util's precompiled header, which
  # is only valid with the same code model.
  set(CMAKE_CXX_COMPILE_OPTIONS_PIE ${CMAKE_CXX_COMPILE_OPTIONS_PIC})
  message(STATUS "test3r: Python module for ${Python3_EXECUTABLE} (${Python3_VERSION})")
endif()

# The module itself, once the libraries exist.
function(test3r_python_module)
  file(GLOB sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/python/*.cc)
  pybind11_add_module(test3r_python MODULE NO_EXTRAS ${sources})
  test3r_pch_for_torch_sources(${sources})
  set_target_properties(test3r_python PROPERTIES OUTPUT_NAME test3r
                        LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
  target_link_libraries(test3r_python PRIVATE test3r_exporter test3r_eval test3r_recon)
  target_compile_options(test3r_python PRIVATE ${TEST3R_WARNINGS})
  target_compile_definitions(test3r_python PRIVATE
    TEST3R_DEFAULT_MODEL_DIR="${PROJECT_SOURCE_DIR}/models/test3r_small")
  if(SKBUILD)
    # pip install . (pyproject.toml, scikit-build-core): the module and its stub at the top of
    # site-packages, the bundled model in the environment's share/test3r/ (found from the
    # module's own folder, so the installed package needs no source tree). LibTorch's libraries
    # outside the system folders (PyPI's, scripts/setup.sh --libtorch pip) stay on the RPATH.
    set_target_properties(test3r_python PROPERTIES INSTALL_RPATH_USE_LINK_PATH ON)
    install(TARGETS test3r_python LIBRARY DESTINATION ${SKBUILD_PLATLIB_DIR} COMPONENT python)
    install(FILES ${PROJECT_SOURCE_DIR}/python/test3r.pyi DESTINATION ${SKBUILD_PLATLIB_DIR}
            COMPONENT python)
    set(model_dir share/test3r/models/test3r_small)
    install(FILES ${PROJECT_SOURCE_DIR}/models/test3r_small/config.json
                  ${PROJECT_SOURCE_DIR}/models/test3r_small/model.safetensors
            DESTINATION ${SKBUILD_DATA_DIR}/${model_dir} COMPONENT python)
    # site-packages is lib/pythonX.Y/site-packages below the prefix that holds share/.
    target_compile_definitions(test3r_python PRIVATE
      TEST3R_INSTALLED_MODEL_DIR="../../../${model_dir}")
  endif()
  if(TEST3R_BUILD_TESTS)
    # Debian's pytest; the tests compare against the CLI built next to the module.
    add_test(NAME python_module
             COMMAND ${Python3_EXECUTABLE} -m pytest -q ${PROJECT_SOURCE_DIR}/python/tests)
    set_tests_properties(python_module PROPERTIES ENVIRONMENT
      "PYTHONPATH=${PROJECT_BINARY_DIR}/python;TEST3R_CLI=$<TARGET_FILE:test3r_cli>;TEST3R_SOURCE_DIR=${PROJECT_SOURCE_DIR};OMP_WAIT_POLICY=PASSIVE"
      SKIP_RETURN_CODE 5)
  endif()
endfunction()
