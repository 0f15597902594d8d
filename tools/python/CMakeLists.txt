# The `shaft` Python module (docs/python.md): tools/python/*.cpp → build/python/shaft/_shaft*.so
# beside shaft/__init__.py, so that PYTHONPATH=build/python imports it from the build tree.
file(GLOB _py_src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
pybind11_add_module(_shaft MODULE NO_EXTRAS ${_py_src})
target_link_libraries(_shaft PRIVATE shaft shaft_tool_common OpenVDB::openvdb shaft_warnings)
set(SHAFT_PYTHON_DIR ${CMAKE_BINARY_DIR}/python CACHE INTERNAL "")
# Default visibility: OpenVDB keeps registries in template statics, which hidden copies in the
# module would split from libopenvdb's (a crash in openvdb::initialize). pybind11's own
# namespace stays hidden (it says so itself).
set_target_properties(_shaft PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${SHAFT_PYTHON_DIR}/shaft CXX_VISIBILITY_PRESET default
                      VISIBILITY_INLINES_HIDDEN OFF)
file(GLOB _py_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/shaft/*.py)
foreach(_f ${_py_files})
  get_filename_component(_name ${_f} NAME)
  configure_file(${_f} ${SHAFT_PYTHON_DIR}/shaft/${_name} COPYONLY)
endforeach()
# cmake --install: into the prefix's dist-packages, where Debian's /usr/bin/python3 looks
# (/usr/local/lib/python3.11/dist-packages for the default prefix).
set(SHAFT_PYTHON_INSTALL_DIR "lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/dist-packages"
    CACHE STRING "Where cmake --install puts the shaft package, relative to the prefix")
install(TARGETS _shaft LIBRARY DESTINATION ${SHAFT_PYTHON_INSTALL_DIR}/shaft)
install(FILES ${_py_files} DESTINATION ${SHAFT_PYTHON_INSTALL_DIR}/shaft)
