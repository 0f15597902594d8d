// OpenEXR output through an AtomicOutput's checked stream (every EXR writer uses it: frames,
// previews' siblings, merges). OpenEXR's own file stream deletes its std::ofstream inside
// OutputFile's destructor, where the failure of the last flush is swallowed.
#pragma once

#include <cstdint>
#include <ostream>
#include <string>

#include <OpenEXR/ImfIO.h>

namespace shaft {

/// An Imf::OStream over a std::ostream (AtomicOutput::stream()); throws on a failed write
/// or seek. Give it to Imf::OutputFile(ExrOutStream&, header), destroy the OutputFile (it
/// writes the line offsets then), and commit the AtomicOutput, which checks every byte.
class ExrOutStream : public Imf::OStream {
 public:
  ExrOutStream(std::ostream& os, const std::string& name);
  void write(const char c[], int n) override;
  uint64_t tellp() override;
  void seekp(uint64_t pos) override;

 private:
  std::ostream& os_;
};

}  // namespace shaft
