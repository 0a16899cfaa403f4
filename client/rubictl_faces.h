// rubictl's face subcommands (rubi.v1.Perception / rubi.v1.People):
//
//   rubictl enroll --classroom C --folder DIR [--role toddler|adult|teacher] [--crops]
//     One sub-folder per person; the sub-folder's name is the person's name.
//     JPEG/PNG files are sent as they are, other formats OpenCV reads (PGM,
//     BMP, TIFF...) as raw pixels. --crops marks every image is_face_crop.
//     A person whose enrolment fails is reported and skipped (exit 1 at the
//     end); the daemon stores nothing of that person.
//   rubictl analyze --classroom C IMAGE...
//     Prints each face: box, detection score, identity (name when enrolled,
//     from ListPeople) with confidence, and the top three expressions.
#ifndef RUBI_CLIENT_RUBICTL_FACES_H_
#define RUBI_CLIENT_RUBICTL_FACES_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/rubi_client.h"

namespace rubi::client {

// JPEG/PNG bytes as `encoded`, anything else OpenCV reads as raw pixels.
absl::StatusOr<v1::Image> LoadImageFile(const std::string& path);

int CmdEnroll(RubiClient& client, const std::string& classroom, const std::string& folder,
              const std::string& role, bool crops);
int CmdAnalyze(RubiClient& client, const std::string& classroom,
               const std::vector<std::string>& images);

}  // namespace rubi::client

#endif  // RUBI_CLIENT_RUBICTL_FACES_H_
