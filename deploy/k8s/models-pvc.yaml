# The model volume: the training Job writes <name>/<version>/ here, the servers read it
# (ReadWriteMany so that both can mount it).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: pargcn-models
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests: {storage: 1Gi}
